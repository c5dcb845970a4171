// The configuration of the plant of Fig. 1 (plant/plant_model.hpp), its field list
// (common/config_archive.hpp) and its validation.
#pragma once

#include <string>
#include <vector>

#include <Eigen/Dense>

#include "common/config_archive.hpp"

namespace ncs {

struct PlantConfig {
  std::string model{"nth-order"};  // "nth-order" (eq. 7) or "qbot" (eqs. 64-65, n=2, hardware-in-the-loop model)
  int order{2};                    // n (qbot: must be 2)
  std::string psi{"0"};            // nth-order: expression in x1..xn
  std::vector<std::string> phi;    // nth-order: r expressions
  Eigen::VectorXd theta;           // true parameter (r)
  Eigen::VectorXd x0;              // initial state (n)
  std::string disturbance{"0"};    // additive d(t, x) on xdot_n: expression in t, x1..xn
  std::string damping{"v2"};       // qbot: "v2" -> -theta v^2 as printed (65); "v-abs-v" -> -theta v|v|
  std::string integrator{"rk4"};   // "rk4": fixed step with `substeps` per sample period (lockstep-reproducible);
                                   // "dopri5": error-controlled (abs_tol, rel_tol)
  int substeps{10};
  double abs_tol{1e-9}, rel_tol{1e-9};

  template <typename Archive>
  void Serialize(Archive* a) {
    a->Visit(NCS_NVP(model).doc("nth-order (eq. 7) or qbot (eqs. 64-65)"));
    a->Visit(NCS_NVP(order)
                 .doc("n (qbot: 2)")
                 .fallback([this] { return model == "qbot" ? 2 : order; })
                 .check_now([](const int& v) {  // x0's default has this size
                   return expect(v >= 1 && v <= kScenarioMaxDim, "expected 1.." + std::to_string(kScenarioMaxDim) +
                                                                     " (MAX_DIM of idl/ncs.idl), got " +
                                                                     std::to_string(v));
                 }));
    a->Visit(NCS_NVP(psi).doc("nth-order: expression in x1..xn"));
    a->Visit(NCS_NVP(phi).doc("nth-order: the r regressor expressions"));
    a->Visit(NCS_NVP(theta).doc("true parameter (r values)"));
    a->Visit(NCS_NVP(x0).doc("initial state (n values; default zeros)").fallback([this] {
      return Eigen::VectorXd(Eigen::VectorXd::Zero(order));
    }));
    a->Visit(NCS_NVP(disturbance).doc("additive d(t, x) on xdot_n: expression in t, x1..xn"));
    a->Visit(NCS_NVP(damping).doc("qbot: v2 (-theta v^2, as printed in (65)) or v-abs-v (-theta v|v|)"));
    a->Visit(NCS_NVP(integrator).doc("rk4 (fixed step, substeps per period) or dopri5 (abs_tol, rel_tol)"));
    a->Visit(NCS_NVP(substeps).doc("rk4: steps per sample period").check([](const int& v) {
      return expect(v >= 1 && v <= 100000, "expected 1..100000, got " + std::to_string(v));
    }));
    a->Visit(NCS_NVP(abs_tol).doc("dopri5: absolute tolerance").check([](const double& v) {
      return expect(v > 0 && v <= 1, "expected 0 < abs_tol <= 1, got " + config_number(v));
    }));
    a->Visit(NCS_NVP(rel_tol).doc("dopri5: relative tolerance").check([](const double& v) {
      return expect(v >= 0 && v <= 1, "expected 0 <= rel_tol <= 1, got " + config_number(v));
    }));
  }
};

// Checks every field; throws std::invalid_argument whose message starts with the field name, e.g.
// "x0: expected 2 values (order), got 3" or "phi[1]: in expression 'x3' ...". Expression errors are
// ncs::ExpressionError (a std::invalid_argument).
void validate(const PlantConfig& cfg);

// The number of unknown parameters r of the configured model (phi.size() for nth-order, 1 for qbot).
int parameter_count(const PlantConfig& cfg);

}  // namespace ncs
