#include "sim.hpp"

#include <cmath>

#include <Eigen/Geometry>

namespace etsc {

void Stepper::pin_state(double *q, double *v) const {
  const int nq = m->nq, nv = m->nv;
  if (qpos_of_q.empty()) {
    for (int i = 0; i < nq; ++i) q[i] = d->qpos[i];
  } else {
    for (int i = 0; i < nq; ++i) q[i] = d->qpos[qpos_of_q[i]];
  }
  const double w = d->qpos[3], x = d->qpos[4], y = d->qpos[5], z = d->qpos[6];
  q[3] = x;
  q[4] = y;
  q[5] = z;
  q[6] = w;
  const Eigen::Matrix3d R = Eigen::Quaterniond(w, x, y, z).normalized().toRotationMatrix();
  if (qvel_of_v.empty()) {
    for (int i = 0; i < nv; ++i) v[i] = d->qvel[i];
  } else {
    for (int i = 0; i < nv; ++i) v[i] = d->qvel[qvel_of_v[i]];
  }
  const double p0 = d->qvel[0], p1 = d->qvel[1], p2 = d->qvel[2];
  for (int j = 0; j < 3; ++j) v[j] = p0 * R(0, j) + p1 * R(1, j) + p2 * R(2, j);  // R^T ṗ_B
}

void Stepper::measure(std::array<bool, 2> &in_contact, double *wrenches) const {
  in_contact = {false, false};
  for (int i = 0; i < 12; ++i) wrenches[i] = 0.0;
  mjtNum f6[6];
  for (int i = 0; i < d->ncon; ++i) {
    const mjContact &con = d->contact[i];
    const int f1 = geom_foot[con.geom[0]], f2 = geom_foot[con.geom[1]];
    if (f1 < 0 && f2 < 0) continue;
    // The contact normal points from geom1 to geom2: the force on the robot is +f when the
    // sole point is geom2 and -f when it is geom1.
    const int k = f1 >= 0 ? f1 : f2;
    const double sign = f1 >= 0 ? -1.0 : 1.0;
    mj_contactForce(m, d, i, f6);
    const double c0 = f6[0], c1 = f6[1], c2 = f6[2];
    const mjtNum *a = con.frame;  // rows: the contact normal and the two tangents
    const double fx = sign * (a[0] * c0 + a[3] * c1 + a[6] * c2);
    const double fy = sign * (a[1] * c0 + a[4] * c1 + a[7] * c2);
    const double fz = sign * (a[2] * c0 + a[5] * c1 + a[8] * c2);
    if (fz <= 0.0) continue;
    in_contact[k] = true;
    const mjtNum *p = con.pos, *o = d->site_xpos + 3 * sole_sites[k];
    const double rx = p[0] - o[0], ry = p[1] - o[1], rz = p[2] - o[2];
    double *w = wrenches + 6 * k;
    w[0] += fx;
    w[1] += fy;
    w[2] += fz;
    w[3] += ry * fz - rz * fy;
    w[4] += rz * fx - rx * fz;
    w[5] += rx * fy - ry * fx;
  }
}

void Stepper::step(const double *tau, bool &fell, bool &diverged) const {
  if (tau_of_ctrl.empty()) {
    for (int i = 0; i < m->nu; ++i) d->ctrl[i] = tau[i];
  } else {
    for (int i = 0; i < m->nu; ++i) d->ctrl[i] = tau[tau_of_ctrl[i]];
  }
  for (int s = 0; s < decimation; ++s) mj_step(m, d);
  fell = diverged = false;
  bool finite = true;
  for (int i = 0; i < m->nq; ++i) finite = finite && std::isfinite(d->qpos[i]);
  for (int i = 0; i < m->nv; ++i) finite = finite && std::isfinite(d->qvel[i]);
  if (d->warning[mjWARN_BADQACC].number > 0 || !finite) {
    fell = diverged = true;
    return;
  }
  const double com_z = d->subtree_com[3 * 1 + 2];
  const double up_z = d->xmat[9 * pelvis + 8];  // z component of the pelvis z axis
  const double tilt = std::acos(std::max(-1.0, std::min(1.0, up_z)));
  if (com_z < fall_com_height || tilt > fall_tilt) fell = true;
}

}  // namespace etsc
