// mic-pin's native plant step (mic_pin.sim._plant_step; glue: mic_pin/sim/native.py): one physics step of the
// closed-chain plant (semi-implicit Euler's increments are not here: RK2 and RK4, the run loop's steps) in one call.
//
// PlantStep(model, constraints, prox, dt, integrator, iv, planar) holds one pinocchio::Model (deserialised from the
// text archive that pin.Model.saveToString() writes), its Data and the grasps' RigidConstraintModel / Data, built
// as mic_pin.sim.model.build_plant_model builds them. step(q, v, tau0, a0, held, force) runs the integrator of
// mic_pin.sim.integrators.rk4_step / rk2_step with the same operations in the same order:
//   a0 = constraintDynamics(q, v, tau0) unless given; per later stage, q_s = integrate(q, theta_s),
//   tau_s = force(q_s, v_s, held) (a Python callable: the plant's stage force, its compiled force kernel) and
//   a_s = constraintDynamics(q_s, v_s, tau_s); the stage and final combinations of mic_pin.sim.kernels (rk_first,
//   rk_next, rk4_final, dexp_inv_kernel) written out operation by operation;
// and returns the new (q, v). tick(q, v, tau) is the control tick's constrained dynamics (the sensed wrist wrenches
// come from its multipliers and placement errors, copied into lambda_c / placement_errors); a step from that same
// (q, v) that is not given a0 re-solves the tick's factorisation for tau0 (the proximal loop of
// pinocchio::constraintDynamics on its own factorisation, right-hand side and nle, which depend on (q, v) only:
// the doubles a fresh call computes). The same Eigen and Pinocchio code with the same flags as the pin wheel, and the same
// scalar operations as the numba kernels (no FMA contraction on x86-64 without -march): the same doubles as the
// Python step (tests/test_native_plant.py).
//
// Header-only Pinocchio, as controllers/cpp/arm_batch.cpp (see mic_pin/native_build.py).

#include <pinocchio/multibody.hpp>
#include <pinocchio/algorithm/constrained-dynamics.hpp>
#include <pinocchio/algorithm/joint-configuration.hpp>
#include <pinocchio/serialization.hpp>

#include <pybind11/pybind11.h>
#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include <array>
#include <cstring>
#include <stdexcept>
#include <string>
#include <tuple>
#include <vector>

namespace py = pybind11;
using Model = pinocchio::Model;
using Data = pinocchio::Data;
using Vec = Eigen::VectorXd;
using Map = Eigen::Map<Vec>;
using CMap = Eigen::Map<const Vec>;
using Mat4 = Eigen::Matrix<double, 4, 4, Eigen::RowMajor>;
using DArray = py::array_t<double, py::array::c_style>;
// (six-dimensional, joint1 id, joint1 placement, joint2 id, joint2 placement, Baumgarte Kp, Kd)
using ConstraintSpec = std::tuple<bool, long, std::array<double, 16>, long, std::array<double, 16>, double, double>;

namespace
{
  pinocchio::SE3 se3(const std::array<double, 16> & h)
  {
    Eigen::Map<const Mat4> H(h.data());
    return pinocchio::SE3(H.block<3, 3>(0, 0), H.block<3, 1>(0, 3));
  }

  /// A C-contiguous float64 vector of size n (no copy), else invalid_argument naming `what`.
  const double * vec_in(py::handle h, py::ssize_t n, const char * what)
  {
    if (py::isinstance<py::array_t<double>>(h))
    {
      auto a = py::reinterpret_borrow<py::array>(h);
      if (a.ndim() == 1 && (a.flags() & py::array::c_style) && a.shape(0) == n)
        return static_cast<const double *>(a.data());
    }
    throw std::invalid_argument(
      std::string(what) + " must be a C-contiguous float64 vector of size " + std::to_string(n));
  }

  /// out = dexp^-1_theta v (mic_pin.sim.kernels.dexp_inv_kernel: the object joint's entries from iv).
  void dexp_inv(const double * theta, const double * v, int nv, int iv, bool planar, double * out)
  {
    for (int j = 0; j < nv; ++j)
      out[j] = v[j];
    if (planar)
    {
      const double tx = theta[iv], ty = theta[iv + 1], tw = theta[iv + 2];
      const double ux = v[iv], uy = v[iv + 1], uw = v[iv + 2];
      const double a0 = -tw * uy + ty * uw, a1 = tw * ux - tx * uw;
      const double b0 = -tw * a1, b1 = tw * a0;
      out[iv] = ux + 0.5 * a0 + b0 / 12.0;
      out[iv + 1] = uy + 0.5 * a1 + b1 / 12.0;
      out[iv + 2] = uw;
      return;
    }
    const double r0 = theta[iv], r1 = theta[iv + 1], r2 = theta[iv + 2];
    const double p0 = theta[iv + 3], p1 = theta[iv + 4], p2 = theta[iv + 5];
    const double v0 = v[iv], v1 = v[iv + 1], v2 = v[iv + 2], w0 = v[iv + 3], w1 = v[iv + 4], w2 = v[iv + 5];
    const double c0 = p1 * v2 - p2 * v1 + r1 * w2 - r2 * w1;
    const double c1 = p2 * v0 - p0 * v2 + r2 * w0 - r0 * w2;
    const double c2 = p0 * v1 - p1 * v0 + r0 * w1 - r1 * w0;
    const double c3 = p1 * w2 - p2 * w1, c4 = p2 * w0 - p0 * w2, c5 = p0 * w1 - p1 * w0;
    const double e0 = p1 * c2 - p2 * c1 + r1 * c5 - r2 * c4;
    const double e1 = p2 * c0 - p0 * c2 + r2 * c3 - r0 * c5;
    const double e2 = p0 * c1 - p1 * c0 + r0 * c4 - r1 * c3;
    const double e3 = p1 * c5 - p2 * c4, e4 = p2 * c3 - p0 * c5, e5 = p0 * c4 - p1 * c3;
    out[iv] = v0 + 0.5 * c0 + e0 / 12.0;
    out[iv + 1] = v1 + 0.5 * c1 + e1 / 12.0;
    out[iv + 2] = v2 + 0.5 * c2 + e2 / 12.0;
    out[iv + 3] = w0 + 0.5 * c3 + e3 / 12.0;
    out[iv + 4] = w1 + 0.5 * c4 + e4 / 12.0;
    out[iv + 5] = w2 + 0.5 * c5 + e5 / 12.0;
  }
} // namespace

class PlantStep
{
public:
  PlantStep(
    const std::string & archive,
    const std::vector<ConstraintSpec> & constraints,
    double accuracy,
    double mu,
    int max_iter,
    double dt,
    int integrator,
    int iv,
    bool planar)
  : prox_(accuracy, mu, max_iter)
  , dt_(dt)
  , integrator_(integrator)
  , iv_(iv)
  , planar_(planar)
  {
    model_.loadFromString(archive);
    data_ = Data(model_);
    if (integrator != 2 && integrator != 4)
      throw std::invalid_argument("integrator must be 2 (rk2) or 4 (rk4)");
    if (constraints.empty())
      throw std::invalid_argument("the native plant step needs at least one constraint (a rigid or pivot grasp)");
    const int njv = (int)model_.njoints;
    if (iv < 0 || iv + (planar ? 3 : 6) > model_.nv)
      throw std::invalid_argument("the object's velocity index is out of range");
    for (const auto & c : constraints)
    {
      const long j1 = std::get<1>(c), j2 = std::get<3>(c);
      if (j1 < 0 || j1 >= njv || j2 < 0 || j2 >= njv)
        throw std::invalid_argument("constraint joint id out of range");
      pinocchio::RigidConstraintModel cm(
        std::get<0>(c) ? pinocchio::CONTACT_6D : pinocchio::CONTACT_3D, model_, (pinocchio::JointIndex)j1,
        se3(std::get<2>(c)), (pinocchio::JointIndex)j2, se3(std::get<4>(c)), pinocchio::LOCAL);
      cm.baumgarte_corrector_parameters().Kp = std::get<5>(c);
      cm.baumgarte_corrector_parameters().Kd = std::get<6>(c);
      cmodels_.push_back(cm);
      cdatas_.push_back(pinocchio::RigidConstraintData(cm));
    }
    pinocchio::initConstraintDynamics(model_, data_, cmodels_, cdatas_);
    const int nv = model_.nv;
    for (Vec * w : {&a0_, &a2_, &a3_, &a4_, &th_, &d2_, &d3_, &d4_, &dq_})
      w->setZero(nv);
    qs_ = DArray(model_.nq);
    vs_ = DArray(nv);
    lam_ = DArray((py::ssize_t)data_.lambda_c.size());
    err_ = DArray({(py::ssize_t)cmodels_.size(), (py::ssize_t)6});
    std::fill(lam_.mutable_data(), lam_.mutable_data() + lam_.size(), 0.0);
    std::fill(err_.mutable_data(), err_.mutable_data() + err_.size(), 0.0);
    tick_q_.setZero(model_.nq);
    tick_v_.setZero(nv);
  }

  /// The tick's constrained dynamics at (q, v) under tau (a copy of dv/dt); lambda_c() and placement_errors()
  /// then hold its multipliers and each constraint's contact_placement_error, and a step from (q, v) re-solves.
  DArray tick(py::handle q_in, py::handle v_in, py::handle tau_in)
  {
    const int nq = model_.nq, nv = model_.nv;
    const double * q = vec_in(q_in, nq, "q");
    const double * v = vec_in(v_in, nv, "v");
    Vec a(nv);
    cdyn(q, v, vec_in(tau_in, nv, "tau"), a);
    DArray out(nv);
    std::copy(a.data(), a.data() + nv, out.mutable_data());
    std::copy(data_.lambda_c.data(), data_.lambda_c.data() + data_.lambda_c.size(), lam_.mutable_data());
    double * e = err_.mutable_data();
    for (std::size_t c = 0; c < cdatas_.size(); ++c)
    {
      const auto ev = cdatas_[c].contact_placement_error.toVector();
      for (int k = 0; k < 6; ++k)
        e[6 * c + (std::size_t)k] = ev[k];
    }
    std::copy(q, q + nq, tick_q_.data());
    std::copy(v, v + nv, tick_v_.data());
    factorised_ = true;  // (cdyn cleared it: set after)
    return out;
  }

  /// dv/dt under tau at (q, v), into a_ (the plant's constrained dynamics); the multipliers in data_.lambda_c.
  void cdyn(const double * q, const double * v, const double * tau, Vec & a)
  {
    factorised_ = false;
    a = pinocchio::constraintDynamics(
      model_, data_, CMap(q, model_.nq), CMap(v, model_.nv), CMap(tau, model_.nv), cmodels_, cdatas_, prox_);
  }

  /// The stage at (theta, v_s) from q: q_s = integrate(q, theta) and dv/dt under force(q_s, v_s, held), into a.
  void stage(const double * q, const Vec & theta, const double * vsrc, py::handle held, py::handle force, Vec & a)
  {
    const int nq = model_.nq, nv = model_.nv;
    double * qs = qs_.mutable_data();
    double * vs = vs_.mutable_data();
    Map qsm(qs, nq);
    pinocchio::integrate(model_, CMap(q, nq), theta, qsm);
    std::copy(vsrc, vsrc + nv, vs);
    py::object tau = force(qs_, vs_, held);
    cdyn(qs, vs, vec_in(tau, nv, "the stage force"), a);
  }

  /// One step from (q, v) (rk2_step / rk4_step of mic_pin.sim.integrators); returns the new (q, v).
  ///
  /// a0: dv/dt at (q, v) when known, else None (computed under tau0). held: the held generalised force (the
  /// force callable's third argument). force(q_s, v_s, held) -> the stage's generalised force (float64, nv).
  py::tuple step(py::handle q_in, py::handle v_in, py::handle tau0, py::handle a0_in, py::handle held, py::handle force)
  {
    const int nq = model_.nq, nv = model_.nv;
    const double * q = vec_in(q_in, nq, "q");
    const double * v = vec_in(v_in, nv, "v");
    vec_in(held, nv, "held");
    if (a0_in.is_none())
    {
      const double * t0 = vec_in(tau0, nv, "tau0");
      // (bytes, not values: -0.0 and 0.0 may not give the same doubles)
      if (factorised_ && !std::memcmp(q, tick_q_.data(), sizeof(double) * (std::size_t)nq)
          && !std::memcmp(v, tick_v_.data(), sizeof(double) * (std::size_t)nv))
        resolve(t0, a0_);
      else
        cdyn(q, v, t0, a0_);
      factorised_ = false;
    }
    else
    {
      const double * a = vec_in(a0_in, nv, "a0");
      std::copy(a, a + nv, a0_.data());
    }
    const double h = 0.5 * dt_, c = dt_ / 6.0;
    const double * a0 = a0_.data();
    DArray q_out(nq), v_out(nv);
    double * vn = v_out.mutable_data();
    Vec vstage(nv);
    // rk_first: theta = h v, v_s = v + h a0
    for (int j = 0; j < nv; ++j)
    {
      th_[j] = h * v[j];
      vstage[j] = v[j] + h * a0[j];
    }
    stage(q, th_, vstage.data(), held, force, a2_);
    if (integrator_ == 2)
    {
      // rk_next with hs = dt into (dq, v_out)
      dexp_inv(th_.data(), vstage.data(), nv, iv_, planar_, d2_.data());
      for (int j = 0; j < nv; ++j)
      {
        dq_[j] = dt_ * d2_[j];
        vn[j] = v[j] + dt_ * a2_[j];
      }
    }
    else
    {
      // rk_next(theta2, v2, v, a2, h) -> d2, theta3, v3
      dexp_inv(th_.data(), vstage.data(), nv, iv_, planar_, d2_.data());
      for (int j = 0; j < nv; ++j)
      {
        th_[j] = h * d2_[j];
        vstage[j] = v[j] + h * a2_[j];
      }
      stage(q, th_, vstage.data(), held, force, a3_);
      // rk_next(theta3, v3, v, a3, dt) -> d3, theta4, v4
      dexp_inv(th_.data(), vstage.data(), nv, iv_, planar_, d3_.data());
      for (int j = 0; j < nv; ++j)
      {
        th_[j] = dt_ * d3_[j];
        vstage[j] = v[j] + dt_ * a3_[j];
      }
      stage(q, th_, vstage.data(), held, force, a4_);
      // rk4_final
      dexp_inv(th_.data(), vstage.data(), nv, iv_, planar_, d4_.data());
      for (int i = 0; i < nv; ++i)
      {
        double x = d2_[i] * 2.0;
        x = x + v[i];
        x = x + d3_[i] * 2.0;
        x = x + d4_[i];
        dq_[i] = x * c;
        double y = a2_[i] * 2.0;
        y = y + a0[i];
        y = y + a3_[i] * 2.0;
        y = y + a4_[i];
        vn[i] = v[i] + y * c;
      }
    }
    Map qo(q_out.mutable_data(), nq);
    pinocchio::integrate(model_, CMap(q, nq), dq_, qo);
    return py::make_tuple(q_out, v_out);
  }

  /// The constrained dynamics at (q, v) under tau (a copy); data's multipliers follow (lambda_c()).
  DArray dynamics(py::handle q, py::handle v, py::handle tau)
  {
    const int nv = model_.nv;
    Vec a(nv);
    cdyn(vec_in(q, model_.nq, "q"), vec_in(v, nv, "v"), vec_in(tau, nv, "tau"), a);
    DArray out(nv);
    std::copy(a.data(), a.data() + nv, out.mutable_data());
    return out;
  }

  /// pinocchio::constraintDynamics' proximal loop for tau on the factorisation of the last call (same q, v), into a.
  void resolve(const double * tau_ptr, Vec & a)
  {
    const int nv = model_.nv;
    CMap tau(tau_ptr, nv);
    auto & chol = data_.constraint_chol;
    Eigen::VectorXd & pd = data_.primal_dual_contact_solution;
    const Eigen::VectorXd & rhs = data_.primal_rhs_contact;
    const double mu = prox_.mu;
    int it = 0;
    data_.lambda_c_prox.setZero();
    const Eigen::Index cs = chol.constraintDim();
    for (; it < prox_.max_iter;)
    {
      it++;
      pd.head(cs) = rhs + data_.lambda_c_prox * prox_.mu;
      pd.tail(nv) = tau - data_.nle;
      chol.solveInPlace(pd);
      chol.getDelassusOperatorCholeskyExpression().applyOnTheRight(pd.head(cs), data_.lambda_c);
      data_.lambda_c -= mu * pd.head(cs) + rhs.head(cs);
      prox_.absolute_residual = data_.lambda_c.template lpNorm<Eigen::Infinity>();
      prox_.relative_residual = (pd.head(cs) + data_.lambda_c_prox).template lpNorm<Eigen::Infinity>();
      data_.lambda_c_prox = -pd.head(cs);
      if (prox_.absolute_residual <= prox_.absolute_accuracy || prox_.relative_residual <= prox_.relative_accuracy)
        break;
    }
    prox_.iter = it;
    a = pd.tail(nv);
    data_.lambda_c = -pd.head(cs);
  }

  /// The tick's multipliers (data.lambda_c after tick()): a persistent array, rewritten by each tick.
  DArray lambda_c() const { return lam_; }

  /// The tick's contact_placement_error per constraint, (C, 6): a persistent array, rewritten by each tick.
  DArray placement_errors() const { return err_; }

  int iterations() const { return prox_.iter; }
  int nq() const { return model_.nq; }
  int nv() const { return model_.nv; }
  int integrator() const { return integrator_; }

private:
  Model model_;
  Data data_;
  std::vector<pinocchio::RigidConstraintModel> cmodels_;
  std::vector<pinocchio::RigidConstraintData> cdatas_;
  pinocchio::ProximalSettings prox_;
  double dt_;
  int integrator_, iv_;
  bool planar_;
  Vec a0_, a2_, a3_, a4_, th_, d2_, d3_, d4_, dq_;
  DArray qs_, vs_;  // a stage's configuration and velocity, handed to the force callable
  DArray lam_, err_;  // the tick's multipliers and placement errors (read by the sensed wrenches)
  Vec tick_q_, tick_v_;  // the tick's state
  bool factorised_ = false;  // data_ holds the tick's factorisation at (tick_q_, tick_v_)
};

PYBIND11_MODULE(_plant_step, m)
{
  m.doc() = "mic-pin native plant step: one RK2 / RK4 step of the closed-chain plant in one call";
  m.attr("pinocchio_version") = PINOCCHIO_VERSION;
  py::class_<PlantStep>(m, "PlantStep")
    .def(
      py::init<const std::string &, const std::vector<ConstraintSpec> &, double, double, int, double, int, int, bool>(),
      py::arg("model"), py::arg("constraints"), py::arg("accuracy"), py::arg("mu"), py::arg("max_iter"),
      py::arg("dt"), py::arg("integrator"), py::arg("iv"), py::arg("planar"))
    .def(
      "step", &PlantStep::step, py::arg("q"), py::arg("v"), py::arg("tau0"), py::arg("a0"), py::arg("held"),
      py::arg("force"))
    .def("dynamics", &PlantStep::dynamics, py::arg("q"), py::arg("v"), py::arg("tau"))
    .def("tick", &PlantStep::tick, py::arg("q"), py::arg("v"), py::arg("tau"))
    .def_property_readonly("lambda_c", &PlantStep::lambda_c)
    .def_property_readonly("placement_errors", &PlantStep::placement_errors)
    .def_property_readonly("iterations", &PlantStep::iterations)
    .def_property_readonly("nq", &PlantStep::nq)
    .def_property_readonly("nv", &PlantStep::nv)
    .def_property_readonly("integrator", &PlantStep::integrator);
}
