#include "qp.hpp"

#include <chrono>
#include <cmath>
#include <limits>
#include <stdexcept>

#include <Eigen/Cholesky>

#include <proxsuite/proxqp/dense/dense.hpp>

namespace etsc {

namespace {
constexpr int PDAS_ROUNDS = 3;
constexpr int POINTS_PER_FOOT = 4;

int sign_of(double x) { return (x > 0.0) - (x < 0.0); }

// Euclidean projection of y onto one point's constraint set {|f_x|, |f_y| <= μ f_z,
// f_z <= f_max (f_max > 0)}: the closest feasible of the projections of y onto the affine
// hulls of the set's faces (the projection lies in the relative interior of one of them).
void project_point(const double *y, double mu, double f_max, double *out) {
  const double tol = 1e-12 * (1.0 + std::abs(y[0]) + std::abs(y[1]) + std::abs(y[2]));
  const bool cap = f_max > 0.0;
  double best = std::numeric_limits<double>::infinity();
  auto consider = [&](double cx, double cy, double cz) {
    if (std::abs(cx) > mu * cz + tol || std::abs(cy) > mu * cz + tol) return;
    if (cap && cz > f_max + tol) return;
    const double d = (cx - y[0]) * (cx - y[0]) + (cy - y[1]) * (cy - y[1]) +
                     (cz - y[2]) * (cz - y[2]);
    if (d < best) {
      best = d;
      out[0] = cx, out[1] = cy, out[2] = cz;
    }
  };
  consider(y[0], y[1], y[2]);  // the interior
  consider(0.0, 0.0, 0.0);     // the apex
  const double nn = 1.0 + mu * mu, dd = 1.0 + 2.0 * mu * mu;
  for (int s = -1; s <= 1; s += 2) {
    // side faces s f_x = μ f_z and s f_y = μ f_z (normal (s, 0, -μ) resp. (0, s, -μ))
    const double ax = (s * y[0] - mu * y[2]) / nn, ay = (s * y[1] - mu * y[2]) / nn;
    consider(y[0] - s * ax, y[1], y[2] + mu * ax);
    consider(y[0], y[1] - s * ay, y[2] + mu * ay);
    for (int t = -1; t <= 1; t += 2) {  // side edges along (s μ, t μ, 1)
      const double a = std::max(0.0, (s * mu * y[0] + t * mu * y[1] + y[2]) / dd);
      consider(s * mu * a, t * mu * a, a);
      if (cap) consider(s * mu * f_max, t * mu * f_max, f_max);  // cap corners
    }
    if (cap) {  // cap edges
      consider(s * mu * f_max, y[1], f_max);
      consider(y[0], s * mu * f_max, f_max);
    }
  }
  if (cap) consider(y[0], y[1], f_max);  // the cap
}
}  // namespace

double kkt_natural_residual(const Mat &P, const Vec &q, const Vec &x, double mu,
                            double f_max_scaled) {
  const Eigen::Index n = x.size();
  if (n % 3 != 0 || P.rows() != n || P.cols() != n || q.size() != n) {
    throw std::invalid_argument("kkt_natural_residual: P must be (n, n), q and x (n), n = 3 k");
  }
  if (!P.allFinite() || !q.allFinite() || !x.allFinite()) {
    return std::numeric_limits<double>::infinity();
  }
  const Vec y = x - (P * x + q);
  double r = 0.0;
  for (Eigen::Index i = 0; i < n; i += 3) {
    double p[3];
    project_point(y.data() + i, mu, f_max_scaled, p);
    for (int c = 0; c < 3; ++c) r = std::max(r, std::abs(x[i + c] - p[c]));
  }
  return r;
}

struct ProxState {
  proxsuite::proxqp::dense::QP<double> qp;
  bool initialized = false;
  ProxState(int n, int nc) : qp(n, 0, nc) {}
};

void ModeWorkspace::setup(int k_feet) {
  k = k_feet;
  n_pts = POINTS_PER_FOOT * k;
  n = 3 * n_pts;
  G.setZero(6 * k, n);
  for (int pt = 0; pt < n_pts; ++pt) {
    const int j = pt / POINTS_PER_FOOT;
    G.block<3, 3>(6 * j, 3 * pt).setIdentity();
  }
  P.resize(n, n);
  q.resize(n);
  KG.resize(6 * k, n);
  KC.resize(6 * k, n);
  T.resize(n, n);
  c.resize(n);
  g.resize(n);
  x.resize(n);
  f.resize(n);
  forces.resize(n_pts, 3);
  llt = Eigen::LLT<Mat>(n);
  w.resize(n_pts);
  nw.resize(n_pts);
  last.resize(n_pts);
  has_last = false;
  has_last_forces = false;
  prox.reset();
}

void ContactQP::reset() {
  for (int i = 0; i < 3; ++i) ready_[i] = false;
  last_mode_ = 0;
}

double ContactQP::kkt_residual(const Mat &forces) const {
  if (last_mode_ == 0) return 0.0;
  const ModeWorkspace &ws = modes_[last_mode_ - 1];
  if (forces.rows() != ws.n_pts || forces.cols() != 3) {
    throw std::invalid_argument("kkt_residual: forces must be (" + std::to_string(ws.n_pts) +
                                ", 3), the last solve's");
  }
  Vec x(ws.n);
  for (int i = 0; i < ws.n_pts; ++i)
    for (int c = 0; c < 3; ++c) x[3 * i + c] = forces(i, c) / cfg_.force_scale;
  const double f_max = cfg_.has_f_max() ? cfg_.f_max / cfg_.force_scale : 0.0;
  return kkt_natural_residual(ws.P, ws.q, x, cfg_.mu, f_max);
}

void ContactQP::build(ModeWorkspace &ws, const Eigen::Matrix<double, 6, 1> &b, const Mat &Q_c,
                      const Mat &p) const {
  for (int pt = 0; pt < ws.n_pts; ++pt) {
    const int r0 = 6 * (pt / POINTS_PER_FOOT) + 3, c0 = 3 * pt;
    const double px = p(pt, 0), py = p(pt, 1), pz = p(pt, 2);
    ws.G(r0 + 0, c0 + 1) = -pz;
    ws.G(r0 + 0, c0 + 2) = py;
    ws.G(r0 + 1, c0 + 0) = pz;
    ws.G(r0 + 1, c0 + 2) = -px;
    ws.G(r0 + 2, c0 + 0) = -py;
    ws.G(r0 + 2, c0 + 1) = px;
  }
  // K = √2 [W_G^½ Q_c G ; W_C^½ G]: P = KᵀK + 2εI, q = -2 (Q_c G)ᵀ W_G b / force_scale.
  const double s2 = std::sqrt(2.0);
  const Eigen::Matrix<double, 6, 1> wG = s2 * cfg_.W_G.array().sqrt().matrix();
  Mat &KG = ws.KG, &KC = ws.KC;
  KC.resize(ws.G.rows(), ws.G.cols());  // no-ops after setup: the scratch keeps its size
  KG.noalias() = Q_c * ws.G;
  KG = wG.asDiagonal() * KG;
  const Eigen::Matrix<double, 6, 1> wC = s2 * cfg_.W_C.array().sqrt().matrix();
  for (int j = 0; j < ws.k; ++j) {
    KC.middleRows(6 * j, 6) = wC.asDiagonal() * ws.G.middleRows(6 * j, 6);
  }
  ws.P.noalias() = KG.transpose() * KG;
  // KC^T KC by blocks: KC is block diagonal over the feet (6 rows, 3 columns per point).
  const int ppf = POINTS_PER_FOOT;
  for (int j = 0; j < ws.k; ++j) {
    for (int a = 0; a < ppf; ++a) {
      const auto Ka = KC.block<6, 3>(6 * j, 3 * (ppf * j + a));
      for (int b = 0; b < ppf; ++b) {
        ws.P.block<3, 3>(3 * (ppf * j + a), 3 * (ppf * j + b)).noalias() +=
            Ka.transpose() * KC.block<6, 3>(6 * j, 3 * (ppf * j + b));
      }
    }
  }
  ws.P.diagonal().array() += 2.0 * cfg_.regularization;
  const Eigen::Matrix<double, 6, 1> qb =
      (-s2 * cfg_.W_G.array().sqrt() / cfg_.force_scale * b.array()).matrix();
  ws.q.noalias() = KG.transpose() * qb;
}

bool ContactQP::minimize(ModeWorkspace &ws, const WorkingSet &w, Vec &x) const {
  const double mu = cfg_.mu;
  const double f_max = cfg_.has_f_max() ? cfg_.f_max / cfg_.force_scale : 0.0;
  bool identity = true;
  for (int i = 0; i < ws.n_pts; ++i) {
    if (!w.on[i] || w.top[i] || w.sx[i] != 0 || w.sy[i] != 0) identity = false;
  }
  if (identity) {  // nothing active: the unconstrained minimiser
    ws.llt.compute(ws.P);
    if (ws.llt.info() != Eigen::Success) return false;
    x = -ws.q;
    ws.llt.solveInPlace(x);
    return true;
  }
  // x = T z + c on the working set's affine subspace.
  Mat &T = ws.T;
  Vec &c = ws.c;
  T.setZero(ws.n, ws.n);
  c.setZero(ws.n);
  int nf = 0;
  for (int i = 0; i < ws.n_pts; ++i) {
    const int ix = 3 * i, iy = ix + 1, iz = ix + 2;
    if (!w.on[i]) continue;
    if (w.sx[i] == 0) T(ix, nf++) = 1.0;
    if (w.sy[i] == 0) T(iy, nf++) = 1.0;
    if (w.top[i]) {
      c[iz] = f_max;
      c[ix] = w.sx[i] * mu * f_max;
      c[iy] = w.sy[i] * mu * f_max;
    } else {
      T(iz, nf) = 1.0;
      if (w.sx[i] != 0) T(ix, nf) = w.sx[i] * mu;
      if (w.sy[i] != 0) T(iy, nf) = w.sy[i] * mu;
      ++nf;
    }
  }
  if (nf == 0) {
    x = c;
    return true;
  }
  const auto Tf = T.leftCols(nf);
  const Mat TP = Tf.transpose() * ws.P;
  const Mat H = TP * Tf;
  const Vec rhs = -(TP * c + Tf.transpose() * ws.q);
  Eigen::LLT<Mat> llt(H);
  if (llt.info() != Eigen::Success) return false;
  x = Tf * llt.solve(rhs) + c;
  return true;
}

void ContactQP::working_set_of(const Mat &xp, double tau, WorkingSet &w) const {
  const double mu = cfg_.mu;
  const int n_pts = static_cast<int>(xp.rows());
  w.resize(n_pts);
  for (int i = 0; i < n_pts; ++i) {
    const double fz = xp(i, 2);
    const int on = fz > tau;
    auto side = [&](double f) { return f >= mu * fz - tau ? 1 : (-f >= mu * fz - tau ? -1 : 0); };
    w.on[i] = on;
    w.sx[i] = side(xp(i, 0)) * on;
    w.sy[i] = side(xp(i, 1)) * on;
    w.top[i] = cfg_.has_f_max() && on && fz >= cfg_.f_max / cfg_.force_scale - tau;
  }
}

void ContactQP::project(Mat &f, double f_max) const {
  for (int i = 0; i < f.rows(); ++i) {
    double fz = std::max(f(i, 2), 0.0);
    if (f_max > 0.0) fz = std::min(fz, f_max);
    f(i, 2) = fz;
    const double bound = cfg_.mu * fz;
    for (int c = 0; c < 2; ++c) f(i, c) = std::max(std::min(f(i, c), bound), -bound);
  }
}

bool ContactQP::pdas(ModeWorkspace &ws, const WorkingSet &w0, double tol_p, double tol_d,
                     Vec &x, int &rounds) const {
  const double mu = cfg_.mu;
  const bool has_max = cfg_.has_f_max();
  const double f_max = has_max ? cfg_.f_max / cfg_.force_scale : 0.0;
  WorkingSet &w = ws.w, &nw = ws.nw;
  w = w0;
  Vec &g = ws.g;
  for (int round = 0; round < PDAS_ROUNDS; ++round) {
    ++rounds;
    if (!minimize(ws, w, x)) return false;
    g.noalias() = ws.P * x;
    g += ws.q;
    bool violated = false;
    nw = w;
    for (int i = 0; i < ws.n_pts; ++i) {
      const double fx = x[3 * i], fy = x[3 * i + 1], fz = x[3 * i + 2];
      const double gx = g[3 * i], gy = g[3 * i + 1], gz = g[3 * i + 2];
      const bool on = w.on[i], top = w.top[i];
      const int sx = w.sx[i], sy = w.sy[i];
      const double bound = mu * fz + tol_p;
      const bool neg = on && fz < -tol_p;
      const bool bad_x = sx == 0 && on && std::abs(fx) > bound;
      const bool bad_y = sy == 0 && on && std::abs(fy) > bound;
      const bool over = has_max && !top && on && fz > f_max + tol_p;
      const double nu_x = -sx * gx, nu_y = -sy * gy;
      const bool drop_x = nu_x < -tol_d, drop_y = nu_y < -tol_d;
      const bool drop_top = top && (mu * (nu_x + nu_y) - gz < -tol_d);
      const bool wake = !on && (gz - mu * (std::abs(gx) + std::abs(gy)) < -tol_d);
      if (!(neg || bad_x || bad_y || over || drop_x || drop_y || drop_top || wake)) continue;
      violated = true;
      int nsx = bad_x ? sign_of(fx) : (drop_x ? 0 : sx);
      int nsy = bad_y ? sign_of(fy) : (drop_y ? 0 : sy);
      bool ntop = (top || over) && !drop_top;
      const bool non = (on && !neg) || wake;
      nsx = wake ? (gx > 0 ? -1 : 1) : (neg ? 0 : nsx);
      nsy = wake ? (gy > 0 ? -1 : 1) : (neg ? 0 : nsy);
      ntop = ntop && !(neg || wake);
      nw.on[i] = non;
      nw.sx[i] = nsx;
      nw.sy[i] = nsy;
      nw.top[i] = ntop;
    }
    if (!violated) {
      ws.last = w;
      ws.has_last = true;
      return true;
    }
    w = nw;
  }
  return false;
}

bool ContactQP::primal(ModeWorkspace &ws, Mat x, WorkingSet w, double tol_d, Vec &xw,
                       int &iters) const {
  const double mu = cfg_.mu;
  const bool has_max = cfg_.has_f_max();
  const double f_max = has_max ? cfg_.f_max / cfg_.force_scale : 0.0;
  const int n_pts = ws.n_pts;
  const double inf = std::numeric_limits<double>::infinity();
  // Put x exactly on its working set (it stays feasible).
  for (int i = 0; i < n_pts; ++i) {
    if (!w.on[i]) x.row(i).setZero();
    if (has_max && w.top[i]) x(i, 2) = f_max;
    if (w.sx[i] != 0) x(i, 0) = w.sx[i] * mu * x(i, 2);
    if (w.sy[i] != 0) x(i, 1) = w.sy[i] * mu * x(i, 2);
  }
  Vec g(ws.n);
  for (int it = 0; it < 4 * n_pts + 8; ++it) {
    ++iters;
    if (!minimize(ws, w, xw)) return false;
    // Step to the first constraint outside the working set; kinds per point:
    // 0: f_z >= 0, 1/2: ±f_x <= μ f_z, 3/4: ±f_y <= μ f_z, 5: f_z <= f_max.
    double alpha = inf;
    int bi = -1, bkind = -1;
    for (int i = 0; i < n_pts; ++i) {
      const double dx = xw[3 * i] - x(i, 0), dy = xw[3 * i + 1] - x(i, 1),
                   dz = xw[3 * i + 2] - x(i, 2);
      const bool on = w.on[i], free_x = on && w.sx[i] == 0, free_y = on && w.sy[i] == 0;
      const double slack[6] = {x(i, 2),
                               mu * x(i, 2) - x(i, 0),
                               mu * x(i, 2) + x(i, 0),
                               mu * x(i, 2) - x(i, 1),
                               mu * x(i, 2) + x(i, 1),
                               has_max ? f_max - x(i, 2) : inf};
      const double rate[6] = {-dz, dx - mu * dz, -dx - mu * dz, dy - mu * dz, -dy - mu * dz, dz};
      const bool outside[6] = {on, free_x, free_x, free_y, free_y, on && !w.top[i]};
      for (int kind = 0; kind < 6; ++kind) {
        if (!outside[kind] || !(rate[kind] > 1e-14)) continue;
        const double step = std::max(slack[kind], 0.0) / rate[kind];
        if (step < alpha) {
          alpha = step;
          bi = i;
          bkind = kind;
        }
      }
    }
    if (alpha < 1.0) {
      for (int i = 0; i < n_pts; ++i)
        for (int c = 0; c < 3; ++c) x(i, c) += alpha * (xw[3 * i + c] - x(i, c));
      const int i = bi;
      if (bkind == 0) {
        w.on[i] = 0;
        w.sx[i] = 0;
        w.sy[i] = 0;
        w.top[i] = 0;
        x.row(i).setZero();
      } else if (bkind == 5 && has_max) {
        w.top[i] = 1;
        x(i, 2) = f_max;
      } else if (bkind == 1 || bkind == 2) {
        w.sx[i] = bkind == 1 ? 1 : -1;
      } else {
        w.sy[i] = bkind == 3 ? 1 : -1;
      }
      if (w.sx[i]) x(i, 0) = w.sx[i] * mu * x(i, 2);
      if (w.sy[i]) x(i, 1) = w.sy[i] * mu * x(i, 2);
      continue;
    }
    for (int i = 0; i < n_pts; ++i)
      for (int c = 0; c < 3; ++c) x(i, c) = xw[3 * i + c];
    g.noalias() = ws.P * xw;
    g += ws.q;
    // KKT multipliers of the working set; drop the most negative one.
    double nu_min = inf;
    int mi = -1, mkind = -1;
    for (int i = 0; i < n_pts; ++i) {
      const double gx = g[3 * i], gy = g[3 * i + 1], gz = g[3 * i + 2];
      const double nu_x = -w.sx[i] * gx, nu_y = -w.sy[i] * gy;
      const double nu[4] = {w.sx[i] != 0 ? nu_x : inf, w.sy[i] != 0 ? nu_y : inf,
                            w.top[i] ? -gz + mu * (nu_x + nu_y) : inf,
                            w.on[i] ? inf : gz - mu * (std::abs(gx) + std::abs(gy))};
      for (int kind = 0; kind < 4; ++kind) {
        if (nu[kind] < nu_min) {
          nu_min = nu[kind];
          mi = i;
          mkind = kind;
        }
      }
    }
    if (!(nu_min < -tol_d)) {
      ws.last = w;
      ws.has_last = true;
      return true;
    }
    const int i = mi;
    const double gx = g[3 * i], gy = g[3 * i + 1];
    if (mkind == 0) {
      w.sx[i] = 0;
    } else if (mkind == 1) {
      w.sy[i] = 0;
    } else if (mkind == 2) {
      w.top[i] = 0;
    } else {  // leave the rest point along the steepest edge of the pyramid
      w.on[i] = 1;
      w.sx[i] = gx > 0 ? -1 : 1;
      w.sy[i] = gy > 0 ? -1 : 1;
    }
  }
  return false;
}

bool ContactQP::cold_start(ModeWorkspace &ws, Vec &x0) const {
  Eigen::LLT<Mat> llt(ws.P);
  if (llt.info() != Eigen::Success) return false;
  x0 = llt.solve(-ws.q);
  return x0.allFinite();
}

bool ContactQP::proxqp_solve(ModeWorkspace &ws, Vec &x0) const {
  // ProxQP on the scaled QP: min ½xᵀPx + qᵀx s.t. l <= C x <= u, C the per-point rows of
  // friction_constraints; warm started from its previous solution of this mode.
  const int n = ws.n, nc = 5 * ws.n_pts;
  if (!ws.prox) {
    ws.prox = std::make_shared<ProxState>(n, nc);
    auto &qp = ws.prox->qp;
    qp.settings.eps_abs = 1e-9;
    qp.settings.eps_rel = 0.0;
    qp.settings.max_iter = cfg_.max_iter;
    qp.settings.verbose = false;
    qp.settings.initial_guess = proxsuite::proxqp::InitialGuessStatus::WARM_START_WITH_PREVIOUS_RESULT;
  }
  auto &qp = ws.prox->qp;
  if (!ws.prox->initialized) {
    Mat C = Mat::Zero(nc, n);
    Vec l(nc), u(nc);
    const double inf = 1e20, mu = cfg_.mu;
    for (int i = 0; i < ws.n_pts; ++i) {
      const int r = 5 * i, c = 3 * i;
      C(r, c + 2) = 1.0;
      l[r] = 0.0;
      u[r] = cfg_.has_f_max() ? cfg_.f_max / cfg_.force_scale : inf;
      C(r + 1, c) = 1.0, C(r + 1, c + 2) = -mu, l[r + 1] = -inf, u[r + 1] = 0.0;
      C(r + 2, c) = 1.0, C(r + 2, c + 2) = mu, l[r + 2] = 0.0, u[r + 2] = inf;
      C(r + 3, c + 1) = 1.0, C(r + 3, c + 2) = -mu, l[r + 3] = -inf, u[r + 3] = 0.0;
      C(r + 4, c + 1) = 1.0, C(r + 4, c + 2) = mu, l[r + 4] = 0.0, u[r + 4] = inf;
    }
    qp.init(ws.P, ws.q, proxsuite::nullopt, proxsuite::nullopt, C, l, u);
    ws.prox->initialized = true;
  } else {
    qp.update(ws.P, ws.q, proxsuite::nullopt, proxsuite::nullopt, proxsuite::nullopt,
              proxsuite::nullopt, proxsuite::nullopt);
  }
  qp.solve();
  x0 = qp.results.x;
  return x0.allFinite();
}

void ContactQP::result(const ModeWorkspace &ws, const Mat &forces,
                       const Eigen::Matrix<double, 6, 1> &b, const Mat &Q_c,
                       const std::string &status, bool solved, int iters, QPResult &out) const {
  Vec f(ws.n);
  for (int i = 0; i < ws.n_pts; ++i)
    for (int c = 0; c < 3; ++c) f[3 * i + c] = forces(i, c);
  out.forces = forces;
  out.lambda.resize(ws.G.rows());
  out.lambda.noalias() = ws.G * f;
  out.delta_G = b - Q_c * out.lambda;
  out.status = status;
  out.solved = solved;
  out.iterations = iters;
}

void ContactQP::fallback(ModeWorkspace &ws, const std::string &reason,
                         const Eigen::Matrix<double, 6, 1> &b_in, const Mat &Q_in,
                         const Mat &p_in, int iters, QPResult &out) {
  ++failures;
  ++failure_reasons[reason];
  auto clean = [](double x) { return std::isfinite(x) ? x : 0.0; };
  const Eigen::Matrix<double, 6, 1> b = b_in.unaryExpr(clean);
  const Mat Q_c = Q_in.unaryExpr(clean);
  const Mat p = p_in.unaryExpr(clean);
  build(ws, b, Q_c, p);
  Mat forces;
  if (cfg_.zero_force_on_failure) {
    forces = Mat::Zero(ws.n_pts, 3);
  } else if (ws.has_last_forces) {
    forces = ws.last_forces;
  } else {
    Vec x = Vec::Zero(ws.n);
    if (ws.P.allFinite() && ws.q.allFinite()) {
      Eigen::LLT<Mat> llt(ws.P);
      if (llt.info() == Eigen::Success) x = llt.solve(-ws.q);
      if (!x.allFinite()) x.setZero();
    }
    forces.resize(ws.n_pts, 3);
    for (int i = 0; i < ws.n_pts; ++i)
      for (int c = 0; c < 3; ++c) forces(i, c) = x[3 * i + c] * cfg_.force_scale;
    project(forces, cfg_.has_f_max() ? cfg_.f_max : 0.0);
  }
  result(ws, forces, b, Q_c, "fallback:" + reason, false, iters, out);
}

void ContactQP::solve(const Eigen::Matrix<double, 6, 1> &b, const Mat &Q_c, const Mat &p,
                      int mode, QPResult &out) {
  const auto t0 = std::chrono::steady_clock::now();
  solve_impl(b, Q_c, p, mode, out);
  last_solve_ns = std::chrono::duration_cast<std::chrono::nanoseconds>(
                      std::chrono::steady_clock::now() - t0)
                      .count();
}

void ContactQP::solve_impl(const Eigen::Matrix<double, 6, 1> &b, const Mat &Q_c, const Mat &p,
                           int mode, QPResult &out) {
  ++solves;
  ModeWorkspace &ws = modes_[mode - 1];
  if (!ready_[mode - 1]) {
    ws.setup(mode == 3 ? 2 : 1);
    ready_[mode - 1] = true;
  }
  build(ws, b, Q_c, p);
  last_mode_ = mode;
  if (!ws.P.allFinite() || !ws.q.allFinite()) {
    const bool finite = b.allFinite() && Q_c.allFinite() && p.allFinite();
    fallback(ws, finite ? "non-finite QP data" : "non-finite input", b, Q_c, p, 0, out);
    return;
  }
  if (inject_failures > 0) {
    --inject_failures;
    fallback(ws, "injected", b, Q_c, p, 0, out);
    return;
  }
  // Primal feasibility of a subspace minimiser, tighter than daqp's eps_abs: the active
  // set is the exact one up to round-off (a looser tolerance keeps slightly violated sets).
  const double tol_p = 1e-10 * std::max(1.0, ws.has_last_forces ? ws.last_forces.col(2).maxCoeff() / cfg_.force_scale : 1.0);
  const double tol_d = 1e-12 * std::max(1.0, ws.q.cwiseAbs().maxCoeff());
  Vec &x = ws.x;
  int iters = 0;
  bool ok = !cfg_.proxqp && ws.has_last && pdas(ws, ws.last, tol_p, tol_d, x, iters);
  if (!ok) {
    Vec x0;
    if (cfg_.proxqp ? proxqp_solve(ws, x0) : cold_start(ws, x0)) {
      Mat xp(ws.n_pts, 3);
      for (int i = 0; i < ws.n_pts; ++i)
        for (int c = 0; c < 3; ++c) xp(i, c) = x0[3 * i + c];
      double f_scale = std::max(1.0, xp.col(2).maxCoeff());
      project(xp, cfg_.has_f_max() ? cfg_.f_max / cfg_.force_scale : 0.0);
      WorkingSet start;
      working_set_of(xp, 1e-6 * f_scale, start);
      ok = pdas(ws, start, tol_p, tol_d, x, iters) || primal(ws, xp, start, tol_d, x, iters);
    }
  }
  if (!ok || !x.allFinite()) {
    ws.has_last = false;
    fallback(ws, ok ? "non-finite solution" : "active set did not converge", b, Q_c, p, iters,
             out);
    return;
  }
  Mat &forces = ws.forces;
  forces.resize(ws.n_pts, 3);
  for (int i = 0; i < ws.n_pts; ++i)
    for (int c = 0; c < 3; ++c) forces(i, c) = x[3 * i + c] * cfg_.force_scale;
  project(forces, cfg_.has_f_max() ? cfg_.f_max : 0.0);
  ws.last_forces = forces;
  ws.has_last_forces = true;
  result(ws, forces, b, Q_c, "solved", true, iters, out);
}

// ---- warm-start export/import (pickling; bindings.cpp) -----------------------------------
std::array<ContactQP::ModeWarmStart, 3> ContactQP::export_warm_start() const {
  std::array<ModeWarmStart, 3> out;
  for (int i = 0; i < 3; ++i) {
    ModeWarmStart &o = out[i];
    o.ready = ready_[i];
    if (!o.ready) continue;
    const ModeWorkspace &ws = modes_[i];
    o.has_last = ws.has_last;
    o.last = ws.last;
    o.has_last_forces = ws.has_last_forces;
    if (ws.has_last_forces) o.last_forces = ws.last_forces;
  }
  return out;
}

void ContactQP::import_warm_start(const std::array<ModeWarmStart, 3> &warm) {
  for (int i = 0; i < 3; ++i) {  // check everything before changing anything
    const ModeWarmStart &w = warm[i];
    if (!w.ready) continue;
    const int n_pts = POINTS_PER_FOOT * (i == 2 ? 2 : 1);
    const std::string mode = "warm start of mode " + std::to_string(i + 1) + ": ";
    const WorkingSet &l = w.last;
    if (l.on.size() != n_pts || l.sx.size() != n_pts || l.sy.size() != n_pts ||
        l.top.size() != n_pts) {
      throw std::invalid_argument(mode + "the working set needs " + std::to_string(n_pts) +
                                  " entries in on, sx, sy and top");
    }
    if ((l.on < 0).any() || (l.on > 1).any() || (l.top < 0).any() || (l.top > 1).any() ||
        (l.sx < -1).any() || (l.sx > 1).any() || (l.sy < -1).any() || (l.sy > 1).any()) {
      throw std::invalid_argument(mode + "on and top must be 0 or 1, sx and sy -1, 0 or 1");
    }
    if (w.has_last_forces && (w.last_forces.rows() != n_pts || w.last_forces.cols() != 3 ||
                              !w.last_forces.allFinite())) {
      throw std::invalid_argument(mode + "last_forces must be finite of shape (" +
                                  std::to_string(n_pts) + ", 3)");
    }
  }
  for (int i = 0; i < 3; ++i) {
    const ModeWarmStart &w = warm[i];
    ready_[i] = w.ready;
    if (!w.ready) continue;
    ModeWorkspace &ws = modes_[i];
    last_mode_ = 0;  // the workspaces' QP data are gone
    ws.setup(i == 2 ? 2 : 1);  // also drops ProxQP's state: a cold start on the next solve
    ws.last = w.last;
    ws.has_last = w.has_last;
    ws.has_last_forces = w.has_last_forces;
    if (w.has_last_forces) ws.last_forces = w.last_forces;
  }
}
// ---- end of warm-start export/import -------------------------------------------------------

}  // namespace etsc
