// mic-pin's native arm update (controllers._arm_batch; glue: controllers/native.py): the per-arm Pinocchio work of
// one control tick, for n arms, in one call.
//
// ArmBatch(models, frame_ids, task_rows, offsets) holds one pinocchio::Model (deserialised from the text archive
// that pin.Model.saveToString() writes) and one pinocchio::Data per arm. update(qs, vs, out) runs, per arm and in
// the order of mic_pin.core.arm.Arm.update:
//   computeAllTerms, updateFramePlacement, getFrameJacobian(LOCAL_WORLD_ALIGNED),
//   getFrameClassicalAcceleration(LOCAL_WORLD_ALIGNED), cholesky::decompose, cholesky::computeMinv
// and writes the packed ArmKinematics fields (placement 4x4, J task rows, nle, Minv, dJ/dt qdot task rows, q, v;
// row-major) at the arm's offsets into the caller's float64 buffer (the MIC kernel's input x, say).
//
// Header-only Pinocchio (PINOCCHIO_ENABLE_TEMPLATE_INSTANTIATION is NOT defined: no libpinocchio_*.so is linked, so
// the Model/Data layout never has to match the wheel's binaries); libboost_serialization (the text archive) is the
// one library linked.

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/compute-all-terms.hpp>
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/cholesky.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/serialization.hpp>

#include "model_cache.hpp"

#include <pybind11/pybind11.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <array>
#include <cmath>
#include <chrono>
#include <stdexcept>
#include <string>
#include <vector>

namespace py = pybind11;
using Model = pinocchio::Model;
using Data = pinocchio::Data;
using RowMat = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using DArray = py::array_t<double, py::array::c_style | py::array::forcecast>;

namespace
{
  enum Field { HE = 0, J = 1, C = 2, HI = 3, DJ = 4, Q = 5, V = 6 };

  struct ArmSlot
  {
    Model model;
    Data data;
    pinocchio::FrameIndex fid;
    std::vector<int> rows;       // task rows of the 6-D LWA (v, w)
    std::array<py::ssize_t, 7> off;  // start of HE, J, C, HI, DJ, Q, V in the output buffer
    Data::Matrix6x J6;           // full frame Jacobian (zeroed once: only the support's columns are ever written)
    Data::MatrixXs Minv;

    ArmSlot(
      const std::string & archive, long frame_id, std::vector<int> rows_, std::array<py::ssize_t, 7> off_)
    : fid((pinocchio::FrameIndex)frame_id)
    , rows(std::move(rows_))
    , off(off_)
    {
      model = mic_pin_native::parsed_model(archive);
      data = Data(model);
      if (frame_id < 0 || (std::size_t)frame_id >= model.frames.size())
        throw std::invalid_argument("frame id out of range");
      for (int r : rows)
        if (r < 0 || r > 5)
          throw std::invalid_argument("task rows must be in 0..5");
      J6 = Data::Matrix6x::Zero(6, model.nv);
      Minv = Data::MatrixXs::Zero(model.nv, model.nv);
    }

    py::ssize_t end() const
    {
      const py::ssize_t m = (py::ssize_t)rows.size(), nv = model.nv, nq = model.nq;
      const py::ssize_t sizes[7] = {16, m * nv, nv, nv * nv, m, nq, nv};
      py::ssize_t e = 0;
      for (int k = 0; k < 7; ++k)
        e = std::max(e, off[k] + sizes[k]);
      return e;
    }

    void run(const double * q, const double * v, double * out)
    {
      const int nq = model.nq, nv = model.nv, m = (int)rows.size();
      Eigen::Map<const Eigen::VectorXd> qm(q, nq), vm(v, nv);
      pinocchio::computeAllTerms(model, data, qm, vm);
      const pinocchio::SE3 & oMf = pinocchio::updateFramePlacement(model, data, fid);
      J6.setZero();  // as the Python binding's fresh zero matrix
      pinocchio::getFrameJacobian(model, data, fid, pinocchio::LOCAL_WORLD_ALIGNED, J6);
      const pinocchio::Motion ac =
        pinocchio::getFrameClassicalAcceleration(model, data, fid, pinocchio::LOCAL_WORLD_ALIGNED);
      pinocchio::cholesky::decompose(model, data);
      pinocchio::cholesky::computeMinv(model, data, Minv);

      Eigen::Map<Eigen::Matrix<double, 4, 4, Eigen::RowMajor>> He(out + off[HE]);
      He = oMf.toHomogeneousMatrix();
      Eigen::Map<RowMat> Jo(out + off[J], m, nv);
      const Eigen::Matrix<double, 6, 1> a6 = ac.toVector();
      double * dj = out + off[DJ];
      for (int i = 0; i < m; ++i)
      {
        Jo.row(i) = J6.row(rows[(std::size_t)i]);
        dj[i] = a6[rows[(std::size_t)i]];
      }
      Eigen::Map<Eigen::VectorXd>(out + off[C], nv) = data.nle;
      Eigen::Map<RowMat>(out + off[HI], nv, nv) = Minv;
      Eigen::Map<Eigen::VectorXd>(out + off[Q], nq) = qm;
      Eigen::Map<Eigen::VectorXd>(out + off[V], nv) = vm;
    }
  };


  /// Whether `seq` is a list or tuple of `n` C-contiguous float64 vectors, the i-th of size(i).
  template<typename Size>
  bool plain_vectors(py::handle seq, std::size_t n, Size size)
  {
    if (!(PyList_Check(seq.ptr()) || PyTuple_Check(seq.ptr())) || (std::size_t)PySequence_Size(seq.ptr()) != n)
      return false;
    for (std::size_t i = 0; i < n; ++i)
    {
      py::handle item = PySequence_Fast_GET_ITEM(seq.ptr(), (Py_ssize_t)i);
      if (!py::isinstance<py::array_t<double>>(item))  // (an ndarray of a dtype equivalent to float64)
        return false;
      auto a = py::reinterpret_borrow<py::array>(item);
      if (a.ndim() != 1 || a.shape(0) != size(i) || !(a.flags() & py::array::c_style))
        return false;
    }
    return true;
  }

  const double * vec_ptr(py::handle h, py::ssize_t n, const char * what, std::vector<DArray> & keep)
  {
    // no copy for a C-contiguous float64 vector (the usual case); otherwise one converted copy, kept alive
    if (py::isinstance<py::array_t<double>>(h))
    {
      auto a = py::reinterpret_borrow<py::array>(h);
      if (a.ndim() == 1 && (a.flags() & py::array::c_style) && a.shape(0) == n)
        return static_cast<const double *>(a.data());
    }
    keep.emplace_back(DArray::ensure(h));
    const DArray & a = keep.back();
    if (!a || a.ndim() != 1 || a.shape(0) != n)
      throw std::invalid_argument(std::string(what) + " has the wrong size");
    return a.data();
  }
} // namespace

class ArmBatch
{
public:
  ArmBatch(
    const std::vector<std::string> & archives,
    const std::vector<long> & frame_ids,
    const std::vector<std::vector<int>> & task_rows,
    const std::vector<std::array<py::ssize_t, 7>> & offsets,
    const std::vector<py::ssize_t> & wrench_offsets)
  : wrench_off_(wrench_offsets)
  {
    const std::size_t n = archives.size();
    if (frame_ids.size() != n || task_rows.size() != n || offsets.size() != n)
      throw std::invalid_argument("models, frame_ids, task_rows and offsets must have one entry per arm");
    arms_.reserve(n);
    for (std::size_t i = 0; i < n; ++i)
    {
      arms_.emplace_back(archives[i], frame_ids[i], task_rows[i], offsets[i]);
      size_ = std::max(size_, arms_.back().end());
    }
    for (py::ssize_t w : wrench_off_)
      size_ = std::max(size_, w + 6);
  }

  /// qs, vs: sequences of per-arm float64 vectors; out: a writable C-contiguous float64 buffer of at least size();
  /// ws (optional): the wrist wrenches (6 each), copied to the wrench offsets.
  void update(py::sequence qs, py::sequence vs, py::array_t<double> out, py::object ws)
  {
    const std::size_t n = arms_.size();
    if ((std::size_t)py::len(qs) != n || (std::size_t)py::len(vs) != n)
      throw std::invalid_argument("one q and one v per arm");
    if (out.ndim() != 1 || !(out.flags() & py::array::c_style) || !out.writeable() || out.shape(0) < size_)
      throw std::invalid_argument("out must be a writable C-contiguous float64 vector of size >= " + std::to_string(size_));
    double * o = out.mutable_data();
    std::vector<DArray> keep;
    if (!ws.is_none())
    {
      py::sequence wseq = py::reinterpret_borrow<py::sequence>(ws);
      if ((std::size_t)py::len(wseq) != wrench_off_.size())
        throw std::invalid_argument("one wrench per wrench offset");
      for (std::size_t k = 0; k < wrench_off_.size(); ++k)
      {
        const double * w = vec_ptr(wseq[k], 6, "wrench", keep);
        std::copy(w, w + 6, o + wrench_off_[k]);
      }
    }
    for (std::size_t i = 0; i < n; ++i)
    {
      ArmSlot & a = arms_[i];
      const double * q = vec_ptr(qs[i], a.model.nq, "q", keep);
      const double * v = vec_ptr(vs[i], a.model.nv, "v", keep);
      a.run(q, v, o);
    }
  }

  /// update() for a caller that left the per-arm arrays and the object rotation unchecked (the measurement
  /// contract's plain case, mic_pin.core.measurement_check.MeasurementChecker.check_plain): returns 1, writing
  /// nothing, unless qs, vs and ws are sequences of one C-contiguous float64 vector of the arm's nq, nv (6) per arm
  /// and H a float64 4x4 array; 2 unless H's rotation passes the contract's test (rows a, b, c: |a|^2 - 1,
  /// |b|^2 - 1, a.b and c - a x b within tol, the same arithmetic as the Python check's); else runs update(), 0.
  int update_plain(py::handle qs, py::handle vs, py::array_t<double> out, py::handle ws, py::handle H, double tol)
  {
    const std::size_t n = arms_.size();
    if (!plain_vectors(qs, n, [&](std::size_t i) { return arms_[i].model.nq; })
        || !plain_vectors(vs, n, [&](std::size_t i) { return arms_[i].model.nv; })
        || !plain_vectors(ws, wrench_off_.size(), [](std::size_t) { return 6; })
        || !py::isinstance<py::array_t<double>>(H))
      return 1;
    auto h = py::reinterpret_borrow<py::array>(H);
    if (h.ndim() != 2 || h.shape(0) != 4 || h.shape(1) != 4)
      return 1;
    const auto r = h.unchecked<double, 2>();
    const double a0 = r(0, 0), a1 = r(0, 1), a2 = r(0, 2), b0 = r(1, 0), b1 = r(1, 1), b2 = r(1, 2);
    const double c0 = r(2, 0), c1 = r(2, 1), c2 = r(2, 2);
    if (
      std::abs(a0 * a0 + a1 * a1 + a2 * a2 - 1.0) > tol || std::abs(b0 * b0 + b1 * b1 + b2 * b2 - 1.0) > tol
      || std::abs(a0 * b0 + a1 * b1 + a2 * b2) > tol || std::abs(c0 - (a1 * b2 - a2 * b1)) > tol
      || std::abs(c1 - (a2 * b0 - a0 * b2)) > tol || std::abs(c2 - (a0 * b1 - a1 * b0)) > tol)
      return 2;
    update(py::reinterpret_borrow<py::sequence>(qs), py::reinterpret_borrow<py::sequence>(vs), out,
           py::reinterpret_borrow<py::object>(ws));
    return 0;
  }

  /// The C++ side alone: `repeats` runs of every arm at the given state (no Python in the loop) [ns per run].
  double time_native(py::sequence qs, py::sequence vs, py::array_t<double> out, int repeats)
  {
    update(qs, vs, out, py::none());  // checks the arguments
    std::vector<DArray> keep;
    std::vector<const double *> q, v;
    for (std::size_t i = 0; i < arms_.size(); ++i)
    {
      q.push_back(vec_ptr(qs[i], arms_[i].model.nq, "q", keep));
      v.push_back(vec_ptr(vs[i], arms_[i].model.nv, "v", keep));
    }
    double * o = out.mutable_data();
    const auto t0 = std::chrono::steady_clock::now();
    for (int r = 0; r < repeats; ++r)
      for (std::size_t i = 0; i < arms_.size(); ++i)
        arms_[i].run(q[i], v[i], o);
    const auto t1 = std::chrono::steady_clock::now();
    return std::chrono::duration<double, std::nano>(t1 - t0).count() / std::max(repeats, 1);
  }

  py::ssize_t size() const { return size_; }
  std::size_t n_arms() const { return arms_.size(); }
  int nq(std::size_t i) const { return arms_.at(i).model.nq; }
  int nv(std::size_t i) const { return arms_.at(i).model.nv; }

private:
  std::vector<ArmSlot> arms_;
  std::vector<py::ssize_t> wrench_off_;
  py::ssize_t size_ = 0;
};

PYBIND11_MODULE(_arm_batch, m)
{
  m.doc() = "mic-pin native arm update: the per-arm Pinocchio work of one control tick for n arms in one call";
  m.attr("pinocchio_version") = PINOCCHIO_VERSION;
  m.attr("eigen_version") = std::to_string(EIGEN_WORLD_VERSION) + "." + std::to_string(EIGEN_MAJOR_VERSION) + "."
                            + std::to_string(EIGEN_MINOR_VERSION);
  m.attr("eigen_max_align_bytes") = EIGEN_MAX_ALIGN_BYTES;
  py::class_<ArmBatch>(m, "ArmBatch")
    .def(
      py::init<
        const std::vector<std::string> &, const std::vector<long> &, const std::vector<std::vector<int>> &,
        const std::vector<std::array<py::ssize_t, 7>> &, const std::vector<py::ssize_t> &>(),
      py::arg("models"), py::arg("frame_ids"), py::arg("task_rows"), py::arg("offsets"),
      py::arg("wrench_offsets") = std::vector<py::ssize_t>{})
    .def("update", &ArmBatch::update, py::arg("qs"), py::arg("vs"), py::arg("out"), py::arg("ws") = py::none())
    .def(
      "update_plain", &ArmBatch::update_plain, py::arg("qs"), py::arg("vs"), py::arg("out"), py::arg("ws"),
      py::arg("H"), py::arg("tol"))
    .def("time_native", &ArmBatch::time_native, py::arg("qs"), py::arg("vs"), py::arg("out"), py::arg("repeats"))
    .def_property_readonly("size", &ArmBatch::size)
    .def_property_readonly("n_arms", &ArmBatch::n_arms)
    .def("nq", &ArmBatch::nq)
    .def("nv", &ArmBatch::nv);
}
