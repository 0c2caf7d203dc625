#pragma once
// Shared helpers for every binding file: include this first.
#include <pybind11/eigen.h>
#include <pybind11/numpy.h>
#include <pybind11/pybind11.h>
#include <pybind11/stl.h>

#include <string>

#include "cdhssrl/grid.hpp"

namespace py = pybind11;

namespace cdhssrl::bind {

/// Converts a numpy array to a row-major double grid, checking dtype, ndim and
/// finiteness; errors name the argument.
inline GridD to_grid_d(const py::handle& obj, const char* name, bool require_finite = true) {
  if (!py::isinstance<py::array>(obj))
    throw std::invalid_argument(std::string(name) + ": expected a 2-D numpy array of float64");
  auto arr = py::reinterpret_borrow<py::array>(obj);
  if (arr.ndim() != 2)
    throw std::invalid_argument(std::string(name) + ": expected a 2-D array, got " +
                                std::to_string(arr.ndim()) + " dimensions");
  const char kind = arr.dtype().kind();
  if (kind != 'f' && kind != 'i' && kind != 'u')
    throw std::invalid_argument(std::string(name) + ": expected a real numeric dtype, got " +
                                std::string(py::str(arr.dtype())));
  auto a = py::array_t<double, py::array::c_style | py::array::forcecast>::ensure(arr);
  GridD out(a.shape(0), a.shape(1));
  std::copy(a.data(), a.data() + a.size(), out.data());
  if (require_finite && !out.allFinite())
    throw std::invalid_argument(std::string(name) + ": contains NaN or infinite values");
  return out;
}

/// Converts a numpy array to a row-major uint8 grid (bool or integer dtype in 0..255).
inline GridU8 to_grid_u8(const py::handle& obj, const char* name) {
  if (obj.is_none()) return GridU8();
  if (!py::isinstance<py::array>(obj))
    throw std::invalid_argument(std::string(name) + ": expected a 2-D numpy array of uint8");
  auto arr = py::reinterpret_borrow<py::array>(obj);
  if (arr.ndim() != 2)
    throw std::invalid_argument(std::string(name) + ": expected a 2-D array, got " +
                                std::to_string(arr.ndim()) + " dimensions");
  const char kind = arr.dtype().kind();
  if (kind != 'b' && kind != 'i' && kind != 'u')
    throw std::invalid_argument(std::string(name) + ": expected a bool or integer dtype, got " +
                                std::string(py::str(arr.dtype())));
  auto a = py::array_t<long long, py::array::c_style | py::array::forcecast>::ensure(arr);
  GridU8 out(a.shape(0), a.shape(1));
  for (py::ssize_t i = 0; i < a.size(); ++i) {
    const long long v = a.data()[i];
    if (v < 0 || v > 255)
      throw std::invalid_argument(std::string(name) + ": values must lie in 0..255");
    out.data()[i] = static_cast<std::uint8_t>(v);
  }
  return out;
}

/// Converts a sequence of flat cell indices, checking the range.
inline std::vector<int> to_cells(const py::handle& obj, const GridGeometry& g, const char* name) {
  auto a = py::array_t<long long, py::array::c_style | py::array::forcecast>::ensure(obj);
  if (!a) throw std::invalid_argument(std::string(name) + ": expected a sequence of flat cell indices");
  if (a.ndim() > 1) throw std::invalid_argument(std::string(name) + ": expected a 1-D sequence of flat cell indices");
  std::vector<int> out;
  out.reserve(static_cast<size_t>(a.size()));
  for (py::ssize_t i = 0; i < a.size(); ++i) {
    const long long v = a.data()[i];
    if (v < 0 || v >= g.size())
      throw std::invalid_argument(std::string(name) + ": cell index " + std::to_string(v) +
                                  " outside the grid of " + std::to_string(g.size()) + " cells");
    out.push_back(static_cast<int>(v));
  }
  return out;
}

/// numpy int64 array of a vector of ints.
inline py::array_t<long long> to_numpy(const std::vector<int>& v) {
  py::array_t<long long> out(static_cast<py::ssize_t>(v.size()));
  std::copy(v.begin(), v.end(), out.mutable_data());
  return out;
}

void register_world(py::module_& m);
void register_costmap(py::module_& m);
void register_planning(py::module_& m);
void register_ompl(py::module_& m);
void register_sensors(py::module_& m);
void register_sim(py::module_& m);
void register_env_core(py::module_& m);
void register_safety(py::module_& m);

}  // namespace cdhssrl::bind
