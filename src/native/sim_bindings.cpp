// The checked binding of the native simulation step (Stepper), on the Python mujoco objects.
#include <cmath>
#include <optional>
#include <string>
#include <vector>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>
#include <nanobind/stl/array.h>
#include <nanobind/stl/optional.h>

#include "sim.hpp"

namespace nb = nanobind;
using namespace nb::literals;

namespace {

using Array1 = nb::ndarray<const double, nb::ndim<1>, nb::c_contig, nb::device::cpu>;
using IntArray1 = nb::ndarray<const long, nb::ndim<1>, nb::c_contig, nb::device::cpu>;

// The address of a mujoco MjModel / MjData after checking its type.
uintptr_t address_of(const nb::handle &obj, const char *type_name) {
  nb::handle cls = obj.type();
  const std::string name = nb::str(cls.attr("__name__")).c_str();
  const std::string module = nb::str(cls.attr("__module__")).c_str();
  if (name != type_name || module.rfind("mujoco", 0) != 0) {
    throw nb::type_error((std::string("expected a mujoco.") + type_name + ", got " + module +
                          "." + name)
                             .c_str());
  }
  nb::object address = obj.attr("_address");
  const unsigned long long addr = PyLong_AsUnsignedLongLong(address.ptr());
  if (addr == static_cast<unsigned long long>(-1) && PyErr_Occurred()) throw nb::python_error();
  if (addr == 0) throw std::invalid_argument(std::string("the ") + type_name + " is null");
  return addr;
}

nb::ndarray<nb::numpy, double> new_array(size_t rows, size_t cols, double **data) {
  const size_t size = rows * (cols == 0 ? 1 : cols);  // cols == 0: a vector
  double *buf = new double[size];
  *data = buf;
  nb::capsule owner(buf, [](void *p) noexcept { delete[] static_cast<double *>(p); });
  if (cols == 0) return nb::ndarray<nb::numpy, double>(buf, {rows}, owner);
  return nb::ndarray<nb::numpy, double>(buf, {rows, cols}, owner);
}

struct PyStepper {
  etsc::Stepper s;
  nb::object model, data;  // keep the Python objects (and so the pointers) alive

  nb::tuple pin_state() const {
    double *q, *v;
    auto qa = new_array(s.m->nq, 0, &q);
    auto va = new_array(s.m->nv, 0, &v);
    s.pin_state(q, v);
    return nb::make_tuple(qa, va);
  }

  nb::tuple measure() const {
    double *w;
    auto wa = new_array(2, 6, &w);
    std::array<bool, 2> touching;
    s.measure(touching, w);
    return nb::make_tuple(touching[0], touching[1], wa);
  }

  nb::tuple step(const Array1 &tau) const {
    if (tau.shape(0) != static_cast<size_t>(s.m->nu)) {
      throw std::invalid_argument("tau must have shape (" + std::to_string(s.m->nu) + ",), got (" +
                                  std::to_string(tau.shape(0)) + ",)");
    }
    for (size_t i = 0; i < tau.shape(0); ++i) {
      if (!std::isfinite(tau.data()[i])) throw std::invalid_argument("tau must be finite");
    }
    bool fell, diverged;
    {
      nb::gil_scoped_release release;
      s.step(tau.data(), fell, diverged);
    }
    return nb::make_tuple(fell, diverged);
  }
};

// A permutation of 0..size-1 that keeps its first `fixed` entries in place (the free joint's),
// as a vector; empty for none given.
std::vector<int> permutation_of(const char *name, const std::optional<IntArray1> &a, size_t size,
                                size_t fixed) {
  if (!a) return {};
  if (a->shape(0) != size) {
    throw std::invalid_argument(std::string(name) + " must have shape (" + std::to_string(size) +
                                ",), got (" + std::to_string(a->shape(0)) + ",)");
  }
  std::vector<int> out(size);
  std::vector<bool> seen(size, false);
  for (size_t i = 0; i < size; ++i) {
    const long k = a->data()[i];
    if (k < 0 || static_cast<size_t>(k) >= size || seen[k]) {
      throw std::invalid_argument(std::string(name) + " must be a permutation of 0.." +
                                  std::to_string(size - 1));
    }
    if (i < fixed && static_cast<size_t>(k) != i) {
      throw std::invalid_argument(std::string(name) + " must keep the free joint's first " +
                                  std::to_string(fixed) + " entries in place");
    }
    seen[k] = true;
    out[i] = static_cast<int>(k);
  }
  return out;
}

PyStepper make_stepper(nb::object model, nb::object data, const IntArray1 &geom_foot,
                       const std::array<int, 2> &sole_sites, int pelvis, int decimation,
                       double fall_com_height, double fall_tilt,
                       const std::optional<IntArray1> &qpos_of_q,
                       const std::optional<IntArray1> &qvel_of_v,
                       const std::optional<IntArray1> &tau_of_ctrl) {
  PyStepper p;
  p.s.m = reinterpret_cast<const mjModel *>(address_of(model, "MjModel"));
  p.s.d = reinterpret_cast<mjData *>(address_of(data, "MjData"));
  const mjModel *m = p.s.m;
  // The data must be of this model: compare the sizes the Python object reports.
  const size_t nq = nb::len(nb::object(data.attr("qpos")));
  const size_t nv = nb::len(nb::object(data.attr("qvel")));
  const size_t nu = nb::len(nb::object(data.attr("ctrl")));
  if (nq != static_cast<size_t>(m->nq) || nv != static_cast<size_t>(m->nv) ||
      nu != static_cast<size_t>(m->nu)) {
    throw std::invalid_argument("the MjData is not of this MjModel (nq, nv, nu differ)");
  }
  if (m->nq != m->nv + 1 || m->nq < 7) {
    throw std::invalid_argument("the MjModel needs a free joint first (nq = nv + 1)");
  }
  if (geom_foot.shape(0) != static_cast<size_t>(m->ngeom)) {
    throw std::invalid_argument("geom_foot needs one entry per geom (" +
                                std::to_string(m->ngeom) + ")");
  }
  p.s.geom_foot.resize(m->ngeom);
  for (int g = 0; g < m->ngeom; ++g) {
    const long f = geom_foot.data()[g];
    if (f < -1 || f > 1) throw std::invalid_argument("geom_foot entries must be -1, 0 or 1");
    p.s.geom_foot[g] = static_cast<int>(f);
  }
  for (int k = 0; k < 2; ++k) {
    if (sole_sites[k] < 0 || sole_sites[k] >= m->nsite) {
      throw std::invalid_argument("sole_sites must be site ids of the model");
    }
  }
  p.s.sole_sites = sole_sites;
  if (pelvis < 0 || pelvis >= m->nbody) throw std::invalid_argument("pelvis must be a body id");
  if (m->nbody < 2) throw std::invalid_argument("the model needs a robot body");
  p.s.pelvis = pelvis;
  if (decimation < 1) throw std::invalid_argument("decimation must be >= 1");
  p.s.decimation = decimation;
  if (!std::isfinite(fall_com_height) || !std::isfinite(fall_tilt)) {
    throw std::invalid_argument("the fall thresholds must be finite");
  }
  p.s.qpos_of_q = permutation_of("qpos_of_q", qpos_of_q, m->nq, 7);
  p.s.qvel_of_v = permutation_of("qvel_of_v", qvel_of_v, m->nv, 6);
  p.s.tau_of_ctrl = permutation_of("tau_of_ctrl", tau_of_ctrl, m->nu, 0);
  p.s.fall_com_height = fall_com_height;
  p.s.fall_tilt = fall_tilt;
  p.model = model;
  p.data = data;
  return p;
}

}  // namespace

// The C++ stepper of a Python etsc_gym._native.Stepper (for runner_bindings.cpp).
const etsc::Stepper &stepper_of(nb::handle stepper) {
  if (!nb::isinstance<PyStepper>(stepper)) {
    throw nb::type_error("expected an etsc_gym._native.Stepper");
  }
  return nb::cast<PyStepper &>(stepper).s;
}

void bind_sim(nb::module_ &mod) {
  nb::class_<PyStepper>(mod, "Stepper")
      .def(nb::new_(&make_stepper), "model"_a, "data"_a, "geom_foot"_a, "sole_sites"_a,
           "pelvis"_a, "decimation"_a, "fall_com_height"_a, "fall_tilt"_a,
           "qpos_of_q"_a.none() = nb::none(), "qvel_of_v"_a.none() = nb::none(),
           "tau_of_ctrl"_a.none() = nb::none(),
           "A described robot's joint order (None: MuJoCo's is pinocchio's): the qpos index of "
           "each pinocchio q entry, the qvel index of each v entry, the τ index of each "
           "actuator.")
      .def("pin_state", &PyStepper::pin_state, "(q, v): MuJoCo's state in pinocchio's conventions.")
      .def("measure", &PyStepper::measure,
           "(left in contact, right in contact, wrenches (2, 6)) about the sole origins.")
      .def("step", &PyStepper::step, "tau"_a,
           "ctrl = τ, the MuJoCo steps of one tick, the failure check: (fell, diverged).");
}
