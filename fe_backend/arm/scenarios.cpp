#include "fe_backend/arm/scenarios.hpp"

#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>
#include <stdexcept>

namespace prestretch::arm {

namespace {

std::vector<std::string> split(const std::string& line) {
  std::vector<std::string> out;
  std::stringstream ss(line);
  std::string item;
  while (std::getline(ss, item, ',')) {
    const auto b = item.find_first_not_of(" \t\r"), e = item.find_last_not_of(" \t\r");
    out.push_back(b == std::string::npos ? "" : item.substr(b, e - b + 1));
  }
  return out;
}

nlohmann::json number_or_null(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(); }

}  // namespace

std::vector<ActivationScenario> table7_scenarios() {
  // Columns of Table 7: m.bi, m.ba, m.br, m.an, m.tr, ΔΘ (deg).
  struct Row { int as; int bi, ba, br, an, tr; double dtheta; };
  static const Row rows[] = {
      {4, 1, 0, 0, 0, 0, 19},     {5, 1, 1, 0, 0, 0, 19.9},   {6, 1, 1, 1, 0, 0, 1.2},
      {7, 1, 1, 1, 1, 0, -4.87},  {8, 1, 1, 1, 1, 1, -11.3},  {9, 1, 1, 1, 0, 1, -7.95},
      {10, 1, 1, 0, 0, 1, -1.47}, {11, 1, 1, 0, 1, 1, -0.91}, {12, 1, 1, 0, 1, 0, 10.4},
      {13, 1, 0, 0, 1, 0, -15.7}, {14, 1, 0, 1, 1, 0, -3.62}, {15, 1, 0, 1, 1, 1, -18.3},
      {16, 1, 0, 1, 0, 1, -1.31}, {17, 1, 0, 1, 0, 0, 16.7},  {18, 0, 0, 1, 0, 0, -3.24},
      {19, 0, 1, 1, 0, 0, 23.3},  {20, 0, 1, 1, 1, 0, -2.76}, {21, 0, 1, 1, 1, 1, -11.1},
      {22, 0, 1, 1, 0, 1, -1.99}, {23, 0, 1, 0, 0, 1, -0.51}, {24, 0, 1, 0, 0, 0, 13.5},
      {25, 0, 1, 0, 1, 0, -5.38}, {26, 0, 1, 0, 1, 1, -15.1}, {27, 0, 0, 0, 1, 1, -57.7},
      {28, 1, 0, 0, 1, 1, 20.6},  {29, 1, 0, 0, 0, 1, -0.94}, {30, 0, 0, 0, 0, 1, -21.2},
      {31, 0, 0, 1, 0, 1, 7.56},  {32, 0, 0, 1, 1, 1, 2.76},  {33, 0, 0, 1, 1, 0, 35.8},
  };
  std::vector<ActivationScenario> out;
  for (const Row& r : rows) {
    ActivationScenario s;
    s.name = "AS " + std::to_string(r.as);
    s.activation = {{"bi", r.bi}, {"ba", r.ba}, {"br", r.br}, {"an", r.an}, {"tr", r.tr}};
    s.paper_delta_theta_deg = r.dtheta;
    out.push_back(s);
  }
  return out;
}

std::vector<ActivationScenario> read_scenarios(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument(path.string() + ": cannot open the scenario file");
  std::vector<std::string> header;
  std::vector<ActivationScenario> out;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    const std::string where = path.string() + ":" + std::to_string(number) + ": ";
    const auto hash = line.find('#');
    if (hash != std::string::npos) line.erase(hash);
    if (line.find_first_not_of(" \t\r") == std::string::npos) continue;
    const auto cells = split(line);
    if (header.empty()) {
      header = cells;
      for (std::size_t c = 0; c < header.size(); ++c)
        if (header[c].empty() || (header[c] == "name" && c != 0))
          throw std::invalid_argument(where + "bad header column " + std::to_string(c + 1) +
                                      " (expected muscle keys such as bi,ba,br,an,tr, optionally name first)");
      continue;
    }
    if (cells.size() != header.size())
      throw std::invalid_argument(where + std::to_string(cells.size()) + " fields, the header has " +
                                  std::to_string(header.size()));
    ActivationScenario s;
    s.name = "AS " + std::to_string(out.size() + 1);
    for (std::size_t c = 0; c < cells.size(); ++c) {
      if (header[c] == "name") {
        if (!cells[c].empty()) s.name = cells[c];
        continue;
      }
      std::size_t used = 0;
      double v = 0.0;
      try {
        v = std::stod(cells[c], &used);
      } catch (const std::exception&) {
        used = 0;
      }
      if (used != cells[c].size() || !(v >= 0.0 && v <= 1.0))
        throw std::invalid_argument(where + "activation '" + cells[c] + "' of '" + header[c] +
                                    "' is not a number in [0, 1]");
      s.activation[header[c]] = v;
    }
    out.push_back(s);
  }
  if (out.empty()) throw std::invalid_argument(path.string() + ": no scenarios");
  return out;
}

nlohmann::json ScenarioSummary::to_json() const {
  nlohmann::json j{{"converged", converged}, {"M_E", elbow_moment_Nmm}, {"wall_seconds", wall_seconds}};
  if (!message.empty()) j["message"] = message;
  j["scenarios"] = nlohmann::json::array();
  for (const ScenarioRecord& s : scenarios)
    j["scenarios"].push_back({{"name", s.name},
                              {"activation", s.activation},
                              {"theta", s.theta_deg},
                              {"delta_theta", s.delta_theta_deg},
                              {"paper_delta_theta", number_or_null(s.paper_delta_theta_deg)},
                              {"force_N", s.step.force_N},
                              {"step", s.step.to_json()}});
  return j;
}

std::string ScenarioSummary::report() const {
  std::ostringstream os;
  char line[256];
  os << "scenario      activation             Θ deg    ΔΘ deg  paper ΔΘ   forces N\n";
  for (const ScenarioRecord& s : scenarios) {
    std::string act;
    for (const auto& [k, a] : s.activation) act += k + (a > 0.5 ? "1 " : "0 ");
    std::snprintf(line, sizeof line, "%-13s %-20s %8.2f %8.2f %9s  ", s.name.c_str(), act.c_str(),
                  s.theta_deg, s.delta_theta_deg,
                  std::isfinite(s.paper_delta_theta_deg) ? std::to_string(s.paper_delta_theta_deg).substr(0, 6).c_str() : "-");
    os << line;
    for (const auto& [k, f] : s.step.force_N) {
      std::snprintf(line, sizeof line, " %s=%.2f", k.c_str(), f);
      os << line;
    }
    os << "\n";
  }
  if (!converged) os << "FAILED: " << message << "\n";
  return os.str();
}

ScenarioSummary run_scenarios(const ArmModel& model, const Prestretch& prestretch,
                              const std::vector<ActivationScenario>& scenarios,
                              const ProtocolOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  // Check everything before the first solve.
  for (const ActivationScenario& s : scenarios)
    for (const auto& [key, a] : s.activation) {
      bool known = false;
      for (const MusclePart& m : model.muscles) known = known || m.key == key;
      if (!known) throw std::invalid_argument(s.name + ": activation for unknown muscle '" + key + "'");
      if (!(a >= 0.0 && a <= 1.0))
        throw std::invalid_argument(s.name + ": activation of '" + key + "' must be in [0, 1]");
    }
  ArmSimulation sim(model, prestretch, options);
  ScenarioSummary out;
  double previous = model.theta_ini_deg;
  auto record = [&](const std::string& name, const std::map<std::string, double>& act, double paper,
                    const StepRecord& step) {
    ScenarioRecord r;
    r.name = name;
    r.activation = act;
    r.theta_deg = step.theta_deg;
    r.delta_theta_deg = step.theta_deg - previous;
    r.paper_delta_theta_deg = paper;
    r.step = step;
    previous = step.theta_deg;
    out.scenarios.push_back(r);
    if (!step.converged) out.message = name + " (" + step.name + "): " + step.message;
    return step.converged;
  };
  std::map<std::string, double> passive;
  for (const MusclePart& m : model.muscles) passive[m.key] = 0.0;
  bool ok = record("AS 1 (LS-1)", passive, -3.07, sim.prestretch_step());
  if (ok) {
    const StepRecord ls2 = sim.angle_step("LS-2 elbow moment", model.theta_ini_deg);
    out.elbow_moment_Nmm = ls2.hinge_moment_Nmm;
    ok = record("AS 2 (LS-2)", passive, 3.39, ls2);
  }
  ok = ok && record("AS 3 (LS-3)", passive, 7.64, sim.load_step("LS-3 gravity", out.elbow_moment_Nmm, true, {}));
  for (std::size_t i = 0; ok && i < scenarios.size(); ++i) {
    std::map<std::string, double> act = passive;
    for (const auto& [k, a] : scenarios[i].activation) act[k] = a;
    ok = record(scenarios[i].name, act, scenarios[i].paper_delta_theta_deg,
                sim.load_step(scenarios[i].name, out.elbow_moment_Nmm, true, act));
  }
  out.converged = ok;
  out.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

}  // namespace prestretch::arm
