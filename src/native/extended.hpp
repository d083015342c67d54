// The extended task space of one tick (Sec. 2.2): the C++ twin of extended_space in
// etsc_gym/dynamics/extended.py (Cholesky forms of Ĵ_T^+, V̂, J_N, Ĵ_T^#, T_E, T_E^-1 and the
// closed-form null rows of Ṫ_E ξ).
#pragma once

#include <Eigen/Cholesky>

#include "state.hpp"

namespace etsc {

enum class Weighting { kdc, idc };

struct Space {
  Weighting kind = Weighting::idc;
  Mat J_sharp;      // Ĵ_T^# (n, m)
  Mat V_hat;        // V̂ (n, r)
  Mat J_N;          // (r, nv)
  Mat T_E, T_E_inv; // (nv, nv)
  Vec T_E_dot_xi;   // (nv)
  Vec xdot_E;       // (nv)
  Mat Lambda_NN;    // V̂^T M_22 V̂ (r, r)
  Eigen::LLT<Mat> Lambda_llt;  // its Cholesky factor
  // scratch
  Mat K, Q, R_inv, Y, R_Y_inv, VtN, KJV, U, V_hat_dot;  // R_inv: unused (triangular solves)
  Mat JJt, QT, KT, QTp, Yp, JNK, JdV, KJVp, skew;
  Vec xdot_N, xi_t, Mxt, Mdxt, Vdx;
  Eigen::LLT<Mat> JJt_llt, Yp_llt;
};

// extended_space of extended.py; throws std::runtime_error (LinAlgError in Python) when Ĵ_T
// loses rank or the projected posture columns become dependent.
void extended_space(const RobotModel &robot, const State &s, Weighting kind, Space &sp);

}  // namespace etsc
