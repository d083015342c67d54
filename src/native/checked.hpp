// What the checked bindings share: the ndarray types they accept and the argument checks.
//
// ETSC_NEED(ok, message) throws std::invalid_argument (Python's ValueError) with `message` when
// `ok` is false; the message is only built then, so a check on a hot path (a step's arguments,
// a plan's rows) costs a comparison and no string.
#pragma once

#include <cmath>
#include <cstddef>
#include <cstdint>
#include <stdexcept>
#include <string>

#include <nanobind/nanobind.h>
#include <nanobind/ndarray.h>

#define ETSC_NEED(ok, message)                                  \
  do {                                                          \
    if (!(ok)) throw std::invalid_argument(std::string(message)); \
  } while (0)

namespace etsc::checked {

template <typename T, size_t D>
using In = nanobind::ndarray<const T, nanobind::ndim<D>, nanobind::c_contig,
                            nanobind::device::cpu>;
template <typename T, size_t D>
using Out =
    nanobind::ndarray<T, nanobind::ndim<D>, nanobind::c_contig, nanobind::device::cpu>;

using Array1 = In<double, 1>;
using Array2 = In<double, 2>;
using Array3 = In<double, 3>;
using Index1 = In<int64_t, 1>;
using Flags1 = In<uint8_t, 1>;
using Flags2 = In<uint8_t, 2>;
using Bools1 = In<bool, 1>;
using Out1 = Out<double, 1>;
using Out2 = Out<double, 2>;
using OutF2 = Out<float, 2>;
using OutI2 = Out<int64_t, 2>;
using OutB1 = Out<bool, 1>;
using OutB2 = Out<bool, 2>;
using OutC1 = Out<int32_t, 1>;

// True when the `n` doubles from `x` are all finite.
inline bool all_finite(const double *x, size_t n) {
  for (size_t k = 0; k < n; ++k) {
    if (!std::isfinite(x[k])) return false;
  }
  return true;
}

inline std::string str(size_t x) { return std::to_string(x); }

// "(a, b)", a shape in a message.
inline std::string shape(size_t a, size_t b) { return "(" + str(a) + ", " + str(b) + ")"; }

}  // namespace etsc::checked
