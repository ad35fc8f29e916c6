#pragma once
// Activation-driven forward simulations (paper 3.2.2, Table 7): after LS-1 … LS-3 (pre-stretch,
// elbow moment back to Θ_ini, gravity) a sequence of activation vectors is applied, each reached
// by ramping the activations linearly from the previous scenario; reported per scenario: the
// elbow angle, ΔΘ to the previous scenario (positive = flexion) and the force through each
// muscle's insertion.
#include <filesystem>
#include <limits>
#include <map>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "fe_backend/arm/protocol.hpp"

namespace prestretch::arm {

struct ActivationScenario {
  std::string name;
  std::map<std::string, double> activation;    // muscle key -> α in [0, 1]; absent keys are 0
  double paper_delta_theta_deg = std::numeric_limits<double>::quiet_NaN();   // Table 7, if known
};

// Paper Table 7, AS 4 … AS 33 with the published ΔΘ (AS 1-3 are LS-1 … LS-3, run first always).
std::vector<ActivationScenario> table7_scenarios();

// A CSV file: a header naming the muscle keys (optionally a first column `name`), then one row of
// activations per scenario; '#' starts a comment. Errors name FILE:LINE.
std::vector<ActivationScenario> read_scenarios(const std::filesystem::path& path);

struct ScenarioRecord {
  std::string name;
  std::map<std::string, double> activation;
  double theta_deg = 0.0, delta_theta_deg = 0.0;
  double paper_delta_theta_deg = std::numeric_limits<double>::quiet_NaN();
  StepRecord step;
};

struct ScenarioSummary {
  bool converged = false;
  std::string message;
  double elbow_moment_Nmm = 0.0;
  std::vector<ScenarioRecord> scenarios;   // AS 1-3 (LS-1 … LS-3) first
  double wall_seconds = 0.0;
  nlohmann::json to_json() const;
  std::string report() const;
};

// Throws std::invalid_argument before any solve for bad pre-stretches, unknown muscle keys or
// activations outside [0, 1]; a step that does not converge ends the run (reported).
ScenarioSummary run_scenarios(const ArmModel& model, const Prestretch& prestretch,
                              const std::vector<ActivationScenario>& scenarios,
                              const ProtocolOptions& options = {});

}  // namespace prestretch::arm
