// The simulation step of MarchSimulation in C++ (stage 2, on the MjModel/MjData of the Python
// object): the estimator (MuJoCo -> pinocchio state), the contact measurement, applying τ over
// the MuJoCo steps of a tick and the failure check. The twins of pin_state, measure_contacts,
// the stepping loop and _check_failure in etsc_gym/sim/simulation.py.
#pragma once

#include <array>
#include <vector>

#include <mujoco/mujoco.h>

namespace etsc {

struct Stepper {
  const mjModel *m = nullptr;
  mjData *d = nullptr;
  std::vector<int> geom_foot;  // per geom: the foot (0, 1) of a sole contact point, else -1
  std::array<int, 2> sole_sites{};
  // A described robot's joint order (empty: MuJoCo's is pinocchio's, the paper robot): the
  // qpos index of each pinocchio q entry, the qvel index of each v entry (the free joint's
  // entries first, in place), and the τ index (pinocchio joint order) of each actuator.
  std::vector<int> qpos_of_q, qvel_of_v, tau_of_ctrl;
  int pelvis = 0;
  int decimation = 2;
  double fall_com_height = 0.55, fall_tilt = 0.7;

  // mj_to_pin: q (nq), v (nv) in pinocchio's conventions and joint order.
  void pin_state(double *q, double *v) const;
  // The feet touching the floor and their contact wrenches about the sole origins (2 x 6).
  void measure(std::array<bool, 2> &in_contact, double *wrenches) const;
  // ctrl = τ (permuted into the actuators' order), `decimation` mj_step, the failure check.
  void step(const double *tau, bool &fell, bool &diverged) const;
};

}  // namespace etsc
