#include "fe_backend/arm/arm_backend.hpp"

#include <chrono>
#include <cmath>
#include <stdexcept>
#include <vector>

namespace prestretch::arm {

namespace {

double number(const std::string& key, const std::string& value) {
  std::size_t used = 0;
  double v = 0.0;
  try {
    v = std::stod(value, &used);
  } catch (const std::exception&) {
    used = 0;
  }
  if (used != value.size() || !std::isfinite(v))
    throw std::invalid_argument("arm backend: option '" + key + "' needs a number, got '" + value + "'");
  return v;
}

// The comma-separated items of an options string, empty ones left out.
std::vector<std::string> option_items(std::string_view text) {
  std::vector<std::string> items;
  std::size_t start = 0;
  while (start <= text.size()) {
    const std::size_t end = std::min(text.find(',', start), text.size());
    if (end > start) items.emplace_back(text.substr(start, end - start));
    start = end + 1;
  }
  return items;
}

}  // namespace

ArmBackendOptions parse_arm_backend_options(std::string_view text) {
  ArmBackendOptions o;
  for (const std::string& item : option_items(text)) {
    const auto eq = item.find('=');
    const std::string key = item.substr(0, eq), value = eq == std::string::npos ? "" : item.substr(eq + 1);
    if (eq == std::string::npos) {
      if (key == "no-contact") o.protocol.contact = false;
      else if (key == "no-bands") o.protocol.bands = false;
      else if (key == "no-muscle-contact") o.protocol.muscle_contact = false;
      else if (key == "slave-contact-tangent") o.protocol.exact_contact_tangent = false;
      else if (key == "ls5-path") o.protocol.ls5_from_ls3 = false;
      else if (key == "no-predictor") o.protocol.solver.tangent_predictor = false;
      else if (key == "quadratic") o.protocol.solver.quadratic_extrapolation = true;
      else if (key == "retry-from-last") o.protocol.solver.retry_from_last_equilibrium = true;
      else if (key == "regularized-pivots") o.protocol.solver.regularize_pivots = true;
      else if (key == "uniform-shift") o.protocol.solver.regularize_pivots = false;
      else if (key == "exact-sections") o.exact_sections = true;
      else o.level = parse_mesh_level(key);   // throws listing coarse|medium|fine
    } else if (key == "mesh") {
      o.mesh_file = value;
    } else if (key == "fibre-frame") {
      const auto frame = fe::parse_fibre_frame(value);
      if (!frame)
        throw std::invalid_argument("arm backend: fibre-frame must be mesh or unstretched, not '" + value + "'");
      o.protocol.fibre_frame = *frame;
    } else if (key == "rtol") {
      o.protocol.solver.residual_tolerance = number(key, value);
      if (!(o.protocol.solver.residual_tolerance >= 0))
        throw std::invalid_argument("arm backend: rtol must be >= 0");
    } else if (key == "atol") {
      o.protocol.solver.absolute_residual_tolerance = number(key, value);
      if (!(o.protocol.solver.absolute_residual_tolerance > 0))
        throw std::invalid_argument("arm backend: atol must be > 0 (N)");
    } else if (key == "moment_lever") {
      o.protocol.solver.moment_lever = number(key, value);
      if (!(o.protocol.solver.moment_lever > 0))
        throw std::invalid_argument("arm backend: moment_lever must be > 0 (mm)");
    } else if (key == "follow_mm") {
      o.protocol.follow_length_mm = number(key, value);
      if (!(o.protocol.follow_length_mm >= 0))
        throw std::invalid_argument("arm backend: follow_mm must be >= 0 (mm; 0: off)");
    } else if (key == "follow_past_elbow_mm") {
      o.protocol.follow_past_elbow_mm = number(key, value);
      if (!(o.protocol.follow_past_elbow_mm >= 0))
        throw std::invalid_argument("arm backend: follow_past_elbow_mm must be >= 0 (mm; 0: off)");
    } else if (key == "pieces") {
      o.protocol.activation_pieces = static_cast<int>(number(key, value));
      if (o.protocol.activation_pieces < 1) throw std::invalid_argument("arm backend: pieces must be >= 1");
    } else if (key == "increments") {
      o.protocol.increments = static_cast<int>(number(key, value));
      if (o.protocol.increments < 1) throw std::invalid_argument("arm backend: increments must be >= 1");
    } else if (key == "gravity_increments") {
      o.protocol.gravity_increments = static_cast<int>(number(key, value));
      if (o.protocol.gravity_increments < 1)
        throw std::invalid_argument("arm backend: gravity_increments must be >= 1");
    } else if (key == "contact_k") {
      o.protocol.contact_stiffness = number(key, value);
      if (!(o.protocol.contact_stiffness > 0)) throw std::invalid_argument("arm backend: contact_k must be > 0");
    } else if (key == "muscle_contact_k") {
      o.protocol.muscle_contact_stiffness = number(key, value);
      if (!(o.protocol.muscle_contact_stiffness > 0))
        throw std::invalid_argument("arm backend: muscle_contact_k must be > 0");
    } else if (key == "contact_smoothing") {
      o.protocol.contact_smoothing = number(key, value);
      if (!(o.protocol.contact_smoothing >= 0))
        throw std::invalid_argument("arm backend: contact_smoothing must be >= 0 (mm)");
    } else if (key == "max_hinge_step_deg") {
      const double deg = number(key, value);
      if (!(deg >= 0)) throw std::invalid_argument("arm backend: max_hinge_step_deg must be >= 0 (0: off)");
      o.protocol.solver.max_hinge_step = deg * M_PI / 180.0;
    } else if (key == "max_turn_deg") {
      const double deg = number(key, value);
      if (!(deg >= 0)) throw std::invalid_argument("arm backend: max_turn_deg must be >= 0 (0: off)");
      o.protocol.solver.max_turn_per_increment = deg * M_PI / 180.0;
    } else if (key == "energy_ls") {
      o.protocol.solver.energy_line_search = number(key, value);
      if (!(o.protocol.solver.energy_line_search >= 0))
        throw std::invalid_argument("arm backend: energy_ls must be >= 0 (0: off)");
    } else if (key == "stall_acceptance") {
      const double factor = number(key, value);
      if (!(factor == 0 || factor >= 1))
        throw std::invalid_argument("arm backend: stall_acceptance must be >= 1 (0: off)");
      o.protocol.solver.stall_acceptance = factor;
    } else if (key == "chord") {
      const double factor = number(key, value);
      if (!(factor >= 0)) throw std::invalid_argument("arm backend: chord must be >= 0 (0: off)");
      o.protocol.solver.chord_below = factor;
    } else if (key == "pt_decay") {
      o.protocol.solver.pseudo_transient_decay = number(key, value);
      if (!(o.protocol.solver.pseudo_transient_decay > 0 && o.protocol.solver.pseudo_transient_decay <= 1))
        throw std::invalid_argument("arm backend: pt_decay must be in (0, 1] (1: off)");
    } else if (key == "volumes") {
      const auto averaging = fe::parse_volume_averaging(value);
      if (!averaging)
        throw std::invalid_argument("arm backend: volumes must be nodal or patch, not '" + value + "'");
      o.protocol.volume_averaging = *averaging;
    } else if (key == "crawl") {
      const double window = number(key, value);
      if (!(window >= 0 && window == std::floor(window)))
        throw std::invalid_argument("arm backend: crawl must be a whole number >= 0 (0: off)");
      o.protocol.solver.crawl_window = static_cast<int>(window);
    } else {
      throw std::invalid_argument("arm backend: unknown option '" + item +
                                  "' (coarse|medium|fine, mesh=FILE, rtol=, atol=, moment_lever=, follow_mm=, follow_past_elbow_mm=, pieces=, increments=, gravity_increments=, contact_k=, muscle_contact_k=, "
                                  "contact_smoothing=, max_hinge_step_deg=, max_turn_deg=, energy_ls=, stall_acceptance=, chord=, pt_decay=, crawl=, volumes=nodal|patch, "
                                  "fibre-frame=mesh|unstretched, no-contact, no-bands, no-muscle-contact, slave-contact-tangent, regularized-pivots, uniform-shift, ls5-path, no-predictor, quadratic, retry-from-last, exact-sections)");
    }
  }
  if (o.exact_sections && !o.mesh_file.empty())
    throw std::invalid_argument("arm backend: exact-sections applies to the built-in meshes, not to mesh=" + o.mesh_file);
  return o;
}

ArmModel load_arm(const ArmBackendOptions& options) {
  if (!options.mesh_file.empty()) {
    if (options.exact_sections)
      throw std::invalid_argument("exact-sections applies to the built-in meshes, not to " + options.mesh_file);
    return read_arm(options.mesh_file);   // throws naming the missing group
  }
  ArmOptions a;
  a.level = options.level;
  a.exact_sections = options.exact_sections;
  return build_arm(a);
}

ArmBackend::ArmBackend(ArmBackendOptions options) : options_(std::move(options)), model_(load_arm(options_)) {}

std::string ArmBackend::name() const {
  const std::string frame = options_.protocol.fibre_frame == ProtocolOptions{}.fibre_frame
                                ? ""
                                : std::string(",fibre-frame=") + fe::to_string(options_.protocol.fibre_frame);
  if (!options_.mesh_file.empty()) return "arm:mesh=" + options_.mesh_file + frame;
  return std::string("arm:") + to_string(options_.level) + (options_.exact_sections ? ",exact-sections" : "") + frame;
}

std::vector<doe::Variable> ArmBackend::variables() const {
  std::vector<doe::Variable> v;
  for (const MusclePart& m : model_.muscles)
    v.push_back({m.key, options_.protocol.lower_bound, options_.protocol.upper_bound});
  return v;
}

std::vector<std::string> ArmBackend::responses() const {
  std::vector<std::string> r{"theta_ls1", "M_E", "theta_ls3", "theta_ex", "theta_fl",
                             "flexion",   "extension", "rom", "r"};
  for (const char* tag : {"_ls4", "_ls6"})
    for (const MusclePart& m : model_.muscles) r.push_back("F_" + m.key + tag);
  return r;
}

fe_backend::Evaluation ArmBackend::evaluate(const fe_backend::NamedValues& point) {
  const auto t0 = std::chrono::steady_clock::now();
  fe_backend::Evaluation e;
  Prestretch pre;
  for (const MusclePart& m : model_.muscles) {
    const auto it = point.find(m.key);
    if (it != point.end()) pre[m.key] = it->second;
  }
  try {
    const ProtocolSummary s = run_protocol(model_, pre, options_.protocol);
    e.diagnostics = s.to_json();
    if (s.converged) {
      e.responses = s.responses();
    } else {
      e.status = fe_backend::Status::failed;
      e.message = "step " + s.failed_step + " did not converge: " + s.message;
    }
  } catch (const std::exception& ex) {
    e.status = fe_backend::Status::failed;
    e.message = ex.what();
  }
  e.wall_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return e;
}

std::string arm_model_revision(std::string_view options) {
  bool frame = false, contact = false;
  for (const std::string& item : option_items(options)) {
    const std::string key = item.substr(0, item.find('='));
    frame = frame || key == "fibre-frame";
    contact = contact || key == "contact_k";
  }
  std::string changed;
  if (!frame) changed += "fibre-frame=unstretched (was mesh)";
  if (!contact) changed += std::string(changed.empty() ? "" : ", ") + "contact_k=400 (was 200)";
  return changed.empty() ? "" : "arm model revision 2: " + changed;
}

std::unique_ptr<fe_backend::Backend> make_arm_backend(std::string_view options) {
  return std::make_unique<ArmBackend>(parse_arm_backend_options(options));
}

}  // namespace prestretch::arm
