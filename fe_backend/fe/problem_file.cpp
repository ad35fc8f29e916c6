#include "fe_backend/fe/problem_file.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>
#include <stdexcept>
#include <toml++/toml.h>

namespace prestretch::fe {

namespace {

class Reader {
 public:
  explicit Reader(std::filesystem::path path) : path_(std::move(path)) {}

  [[noreturn]] void fail(const toml::node* node, const std::string& message) const {
    std::ostringstream os;
    os << path_.string();
    if (node && node->source().begin.line > 0) os << ":" << node->source().begin.line;
    os << ": " << message;
    throw std::invalid_argument(os.str());
  }

  void check_keys(const toml::table& t, const std::set<std::string>& allowed,
                  const std::string& where) const {
    for (const auto& [key, value] : t) {
      if (!allowed.count(std::string(key.str()))) {
        std::string list;
        for (const auto& a : allowed) list += (list.empty() ? "" : ", ") + a;
        fail(&value, "unknown key '" + std::string(key.str()) + "' in " + where + " (known: " +
                         list + ")");
      }
    }
  }

  double number(const toml::table& t, const std::string& key, const std::string& where) const {
    const toml::node* n = t.get(key);
    if (!n) fail(&t, "missing key '" + key + "' in " + where);
    if (auto v = n->value<double>()) {
      if (!std::isfinite(*v)) fail(n, where + "." + key + " must be finite");
      return *v;
    }
    fail(n, where + "." + key + " must be a number");
  }
  double number_or(const toml::table& t, const std::string& key, double fallback,
                   const std::string& where) const {
    return t.get(key) ? number(t, key, where) : fallback;
  }
  double positive(const toml::table& t, const std::string& key, const std::string& where) const {
    const double v = number(t, key, where);
    if (!(v > 0.0)) fail(t.get(key), where + "." + key + " must be positive (got " + fmt(v) + ")");
    return v;
  }
  int integer(const toml::table& t, const std::string& key, int fallback,
              const std::string& where) const {
    const toml::node* n = t.get(key);
    if (!n) return fallback;
    if (auto v = n->value<int64_t>()) return static_cast<int>(*v);
    fail(n, where + "." + key + " must be an integer");
  }
  bool boolean(const toml::table& t, const std::string& key, bool fallback,
               const std::string& where) const {
    const toml::node* n = t.get(key);
    if (!n) return fallback;
    if (auto v = n->value<bool>()) return *v;
    fail(n, where + "." + key + " must be true or false");
  }
  std::string string(const toml::table& t, const std::string& key, const std::string& where) const {
    const toml::node* n = t.get(key);
    if (!n) fail(&t, "missing key '" + key + "' in " + where);
    if (auto v = n->value<std::string>()) return *v;
    fail(n, where + "." + key + " must be a string");
  }
  Eigen::Vector3d vector3(const toml::table& t, const std::string& key,
                          const std::string& where) const {
    const toml::node* n = t.get(key);
    if (!n) fail(&t, "missing key '" + key + "' in " + where);
    const toml::array* a = n->as_array();
    if (!a || a->size() != 3) fail(n, where + "." + key + " must be an array of 3 numbers");
    Eigen::Vector3d v;
    for (int i = 0; i < 3; ++i) {
      auto x = (*a)[i].value<double>();
      if (!x || !std::isfinite(*x)) fail(n, where + "." + key + " must be an array of 3 numbers");
      v[i] = *x;
    }
    return v;
  }
  const toml::table& table(const toml::node& n, const std::string& where) const {
    const toml::table* t = n.as_table();
    if (!t) fail(&n, where + " must be a table");
    return *t;
  }
  std::vector<const toml::table*> tables(const toml::table& root, const std::string& key) const {
    std::vector<const toml::table*> out;
    const toml::node* n = root.get(key);
    if (!n) return out;
    const toml::array* a = n->as_array();
    if (!a) fail(n, "[[" + key + "]] must be an array of tables");
    for (const auto& e : *a) out.push_back(&table(e, "[[" + key + "]]"));
    return out;
  }
  static std::string fmt(double v) {
    std::ostringstream os;
    os << v;
    return os.str();
  }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

// The parameters of the law by their TOML names.
double* parameter(MaterialParameters& p, const std::string& key) {
  if (key == "C1") return &p.C1;
  if (key == "C2") return &p.C2;
  if (key == "k") return &p.k;
  if (key == "C3") return &p.C3;
  if (key == "C4") return &p.C4;
  if (key == "sigma_max") return &p.sigma_max;
  if (key == "lambda_opt") return &p.lambda_opt;
  if (key == "dW_asc") return &p.dW_asc;
  if (key == "nu_asc") return &p.nu_asc;
  if (key == "dW_dsc") return &p.dW_dsc;
  if (key == "nu_dsc") return &p.nu_dsc;
  if (key == "gamma") return &p.gamma;
  return nullptr;
}

Mesh read_mesh(const Reader& r, const toml::table& root) {
  const toml::node* n = root.get("mesh");
  if (!n) r.fail(&root, "missing [mesh] table");
  const toml::table& m = r.table(*n, "[mesh]");
  if (m.get("file")) {
    r.check_keys(m, {"file", "volume_averaging"}, "[mesh]");
    std::filesystem::path file = r.string(m, "file", "[mesh]");
    if (file.is_relative()) file = r.path().parent_path() / file;
    try {
      return read_gmsh(file);
    } catch (const std::exception& e) {
      r.fail(m.get("file"), e.what());
    }
  }
  const std::string generator = m.get("generator") ? r.string(m, "generator", "[mesh]") : "";
  if (generator == "box") {
    r.check_keys(m, {"generator", "lower", "upper", "divisions", "volume_averaging"},
                 "[mesh] (box)");
    const Eigen::Vector3d lo = r.vector3(m, "lower", "[mesh]"), hi = r.vector3(m, "upper", "[mesh]");
    const Eigen::Vector3d d = r.vector3(m, "divisions", "[mesh]");
    try {
      return box_mesh(lo, hi, static_cast<int>(d.x()), static_cast<int>(d.y()),
                      static_cast<int>(d.z()));
    } catch (const std::exception& e) {
      r.fail(&m, e.what());
    }
  }
  if (generator == "spindle") {
    r.check_keys(m, {"generator", "length", "belly_radius", "tendon_radius", "tendon_fraction",
                     "transition_fraction", "refinement", "profile", "volume_averaging"},
                 "[mesh] (spindle)");
    SpindleOptions o;
    o.length = r.number_or(m, "length", o.length, "[mesh]");
    o.belly_radius = r.number_or(m, "belly_radius", o.belly_radius, "[mesh]");
    o.tendon_radius = r.number_or(m, "tendon_radius", o.tendon_radius, "[mesh]");
    o.tendon_fraction = r.number_or(m, "tendon_fraction", o.tendon_fraction, "[mesh]");
    o.transition_fraction = r.number_or(m, "transition_fraction", o.transition_fraction, "[mesh]");
    o.refinement = r.number_or(m, "refinement", o.refinement, "[mesh]");
    if (m.get("profile")) {
      const std::string v = r.string(m, "profile", "[mesh]");
      const auto profile = parse_spindle_profile(v);
      if (!profile)
        r.fail(m.get("profile"), "[mesh].profile must be \"fusiform\" or \"kept-belly\", not \"" + v + "\"");
      o.profile = *profile;
    }
    try {
      return spindle_mesh(o);
    } catch (const std::exception& e) {
      r.fail(&m, e.what());
    }
  }
  r.fail(&m, "[mesh] needs file = \"....msh\" or generator = \"box\" | \"spindle\"");
}

// [mesh] volume_averaging = "nodal" | "patch" (the default, docs/fe.md §1).
VolumeAveraging read_volume_averaging(const Reader& r, const toml::table& root) {
  const toml::table& m = *root.get("mesh")->as_table();   // read_mesh checked it
  if (!m.get("volume_averaging")) return Problem{}.volume_averaging;
  const std::string v = r.string(m, "volume_averaging", "[mesh]");
  if (const auto averaging = parse_volume_averaging(v)) return *averaging;
  r.fail(m.get("volume_averaging"),
         "[mesh].volume_averaging must be \"nodal\" or \"patch\", not \"" + v + "\"");
}

}  // namespace

ProblemFile parse_problem(const std::string& text, const std::filesystem::path& path) {
  const Reader r(path);
  toml::table root;
  try {
    root = toml::parse(text, path.string());
  } catch (const toml::parse_error& e) {
    std::ostringstream os;
    os << path.string() << ":" << e.source().begin.line << ": " << e.description();
    throw std::invalid_argument(os.str());
  }
  r.check_keys(root, {"mesh", "region", "dirichlet", "traction", "hinge", "step", "solver"},
               "the problem file");
  ProblemFile out;
  Problem& p = out.problem;
  p.mesh = read_mesh(r, root);
  p.volume_averaging = read_volume_averaging(r, root);

  const auto regions = r.tables(root, "region");
  if (regions.empty()) r.fail(&root, "no [[region]] tables: every mesh region needs a material");
  std::set<std::string> material_keys = {"name", "preset", "fibre", "density", "fibre_frame"};
  for (const char* k : {"C1", "C2", "k", "C3", "C4", "sigma_max", "lambda_opt", "dW_asc", "nu_asc",
                        "dW_dsc", "nu_dsc", "gamma"})
    material_keys.insert(k);
  for (const toml::table* t : regions) {
    r.check_keys(*t, material_keys, "[[region]]");
    RegionSetup setup;
    setup.name = r.string(*t, "name", "[[region]]");
    const std::string where = "region '" + setup.name + "'";
    if (std::find(p.mesh.region_names.begin(), p.mesh.region_names.end(), setup.name) ==
        p.mesh.region_names.end()) {
      std::string list;
      for (const auto& n : p.mesh.region_names) list += (list.empty() ? "" : ", ") + n;
      r.fail(t->get("name"), "the mesh has no region '" + setup.name + "' (regions: " + list + ")");
    }
    const std::string preset = t->get("preset") ? r.string(*t, "preset", where) : "muscle";
    if (preset == "muscle") setup.material = MaterialParameters::muscle();
    else if (preset == "tendon") setup.material = MaterialParameters::tendon();
    else if (preset == "transition") setup.material = MaterialParameters::transition();
    else r.fail(t->get("preset"), where + ": preset must be muscle, tendon or transition");
    for (const auto& [key, value] : *t) {
      double* target = parameter(setup.material, std::string(key.str()));
      if (!target) continue;
      const double v = r.number(*t, std::string(key.str()), where);
      // γ may be 0 (tendon); every other parameter must be positive.
      if (key.str() == "gamma" ? !(v >= 0.0 && v <= 1.0) : !(v > 0.0))
        r.fail(&value, where + ": parameter " + std::string(key.str()) + " = " + Reader::fmt(v) +
                           (key.str() == "gamma" ? " must be in [0, 1]" : " must be positive"));
      *target = v;
    }
    if (t->get("fibre")) {
      setup.fibre = r.vector3(*t, "fibre", where);
      if (!(setup.fibre.norm() > 0.0)) r.fail(t->get("fibre"), where + ": fibre vector has zero length");
    }
    if (t->get("fibre_frame")) {
      const std::string v = r.string(*t, "fibre_frame", where);
      const auto frame = parse_fibre_frame(v);
      if (!frame)
        r.fail(t->get("fibre_frame"), where + ": fibre_frame must be \"mesh\" or \"unstretched\", not \"" + v + "\"");
      setup.material.fibre_frame = *frame;
    }
    if (t->get("density")) {
      setup.density = r.number(*t, "density", where);
      if (!(setup.density >= 0.0)) r.fail(t->get("density"), where + ": density must be >= 0");
    }
    try {
      setup.material.validate();
    } catch (const std::exception& e) {
      r.fail(t, where + ": " + e.what());
    }
    p.regions.push_back(setup);
  }

  auto check_node_set = [&](const toml::table& t, const std::string& set) {
    if (!p.mesh.node_sets.count(set)) {
      std::string list;
      for (const auto& [n, v] : p.mesh.node_sets) list += (list.empty() ? "" : ", ") + n;
      r.fail(t.get("set"), "the mesh has no node set '" + set + "' (sets: " + list + ")");
    }
  };
  for (const toml::table* t : r.tables(root, "dirichlet")) {
    r.check_keys(*t, {"set", "fixed", "displacement"}, "[[dirichlet]]");
    DirichletCondition d;
    d.node_set = r.string(*t, "set", "[[dirichlet]]");
    check_node_set(*t, d.node_set);
    if (t->get("displacement")) d.displacement = r.vector3(*t, "displacement", "[[dirichlet]]");
    if (const toml::node* f = t->get("fixed")) {
      const toml::array* a = f->as_array();
      if (!a || a->size() != 3) r.fail(f, "[[dirichlet]].fixed must be an array of 3 booleans");
      for (int i = 0; i < 3; ++i) {
        auto b = (*a)[i].value<bool>();
        if (!b) r.fail(f, "[[dirichlet]].fixed must be an array of 3 booleans");
        d.fixed[i] = *b;
      }
    }
    p.dirichlet.push_back(d);
  }
  for (const toml::table* t : r.tables(root, "traction")) {
    r.check_keys(*t, {"set", "traction"}, "[[traction]]");
    Traction tr;
    tr.face_set = r.string(*t, "set", "[[traction]]");
    if (!p.mesh.face_sets.count(tr.face_set))
      r.fail(t->get("set"), "the mesh has no face set '" + tr.face_set + "'");
    tr.traction = r.vector3(*t, "traction", "[[traction]]");
    p.tractions.push_back(tr);
  }
  if (const toml::node* hn = root.get("hinge")) {
    const toml::table& t = r.table(*hn, "[hinge]");
    r.check_keys(t, {"set", "axis_point", "axis_direction", "mass", "centre_of_mass", "follow_length"}, "[hinge]");
    RigidHinge h;
    h.node_set = r.string(t, "set", "[hinge]");
    check_node_set(t, h.node_set);
    h.axis_point = r.vector3(t, "axis_point", "[hinge]");
    h.axis_direction = r.vector3(t, "axis_direction", "[hinge]");
    if (!(h.axis_direction.norm() > 0.0))
      r.fail(t.get("axis_direction"), "[hinge].axis_direction has zero length");
    h.mass = r.number_or(t, "mass", 0.0, "[hinge]");
    if (h.mass < 0.0) r.fail(t.get("mass"), "[hinge].mass must be >= 0");
    if (t.get("centre_of_mass")) h.centre_of_mass = r.vector3(t, "centre_of_mass", "[hinge]");
    h.follow_length = r.number_or(t, "follow_length", 0.0, "[hinge]");
    if (h.follow_length < 0.0) r.fail(t.get("follow_length"), "[hinge].follow_length must be >= 0 (mm; 0: off)");
    p.hinge = h;
  }

  const auto steps = r.tables(root, "step");
  if (steps.empty()) r.fail(&root, "no [[step]] tables: nothing to solve");
  for (const toml::table* t : steps) {
    r.check_keys(*t, {"name", "increments", "gravity", "traction_scale", "displacement_scale",
                      "hinge_moment", "hinge_angle_deg", "fibre"},
                 "[[step]]");
    LoadStep s;
    s.name = t->get("name") ? r.string(*t, "name", "[[step]]") : "";
    const std::string where = "step '" + (s.name.empty() ? std::to_string(p.steps.size() + 1) : s.name) + "'";
    s.increments = r.integer(*t, "increments", 10, where);
    if (s.increments < 1) r.fail(t->get("increments"), where + ": increments must be >= 1");
    if (t->get("gravity")) s.gravity = r.vector3(*t, "gravity", where);
    if (t->get("traction_scale")) s.traction_scale = r.number(*t, "traction_scale", where);
    if (t->get("displacement_scale")) s.displacement_scale = r.number(*t, "displacement_scale", where);
    if (t->get("hinge_moment")) s.hinge_moment = r.number(*t, "hinge_moment", where);
    if (t->get("hinge_angle_deg")) s.hinge_angle = r.number(*t, "hinge_angle_deg", where) * M_PI / 180.0;
    if ((s.hinge_moment || s.hinge_angle) && !p.hinge)
      r.fail(t, where + ": hinge target but the problem has no [hinge]");
    if (s.hinge_moment && s.hinge_angle)
      r.fail(t, where + ": give hinge_moment or hinge_angle_deg, not both");
    if (const toml::node* fn = t->get("fibre")) {
      const toml::table& ft = r.table(*fn, where + ".fibre");
      for (const auto& [region, value] : ft) {
        const std::string name(region.str());
        if (std::find(p.mesh.region_names.begin(), p.mesh.region_names.end(), name) ==
            p.mesh.region_names.end())
          r.fail(&value, where + ": fibre load for unknown region '" + name + "'");
        const toml::table& lt = r.table(value, where + ".fibre." + name);
        r.check_keys(lt, {"prestretch", "activation"}, where + ".fibre." + name);
        FibreLoad load;
        load.prestretch = r.number_or(lt, "prestretch", 0.0, where);
        load.activation = r.number_or(lt, "activation", 0.0, where);
        if (load.activation < 0.0 || load.activation > 1.0)
          r.fail(lt.get("activation"), where + ": activation of '" + name + "' must be in [0, 1]");
        s.fibre[name] = load;
      }
    }
    p.steps.push_back(s);
  }

  if (const toml::node* sn = root.get("solver")) {
    const toml::table& t = r.table(*sn, "[solver]");
    r.check_keys(t, {"residual_tolerance", "absolute_residual_tolerance", "max_newton_iterations",
                     "min_increment", "max_increment", "growth_factor", "cutback_factor",
                     "line_search", "retry_from_last_equilibrium", "secant_attempt_iterations", "extrapolate", "quadratic_extrapolation", "tangent_predictor", "verbose", "stagnation_iterations",
                     "crawl_window", "pseudo_transient", "pseudo_transient_shift",
                     "pseudo_transient_iterations", "pseudo_transient_sticky",
                     "pseudo_transient_decay", "reuse_factorization", "max_hinge_step_deg",
                     "max_turn_per_increment_deg",
                     "forcing_max", "shifted_after_indefinite", "regularize_pivots",
                     "max_regularized_pivots", "assembly_threads",
                     "divergence_factor", "energy_line_search", "stall_acceptance", "chord_below",
                     "moment_lever"},
                 "[solver]");
    SolverOptions& o = out.options;
    if (t.get("residual_tolerance")) o.residual_tolerance = r.positive(t, "residual_tolerance", "[solver]");
    if (t.get("absolute_residual_tolerance"))
      o.absolute_residual_tolerance = r.positive(t, "absolute_residual_tolerance", "[solver]");
    o.max_newton_iterations = r.integer(t, "max_newton_iterations", o.max_newton_iterations, "[solver]");
    if (o.max_newton_iterations < 1) r.fail(t.get("max_newton_iterations"), "[solver].max_newton_iterations must be >= 1");
    if (t.get("moment_lever")) o.moment_lever = r.positive(t, "moment_lever", "[solver]");
    if (t.get("min_increment")) o.min_increment = r.positive(t, "min_increment", "[solver]");
    if (t.get("max_increment")) o.max_increment = r.positive(t, "max_increment", "[solver]");
    if (t.get("growth_factor")) o.growth_factor = r.positive(t, "growth_factor", "[solver]");
    if (t.get("cutback_factor")) o.cutback_factor = r.positive(t, "cutback_factor", "[solver]");
    if (o.cutback_factor >= 1.0) r.fail(t.get("cutback_factor"), "[solver].cutback_factor must be < 1");
    o.line_search = r.boolean(t, "line_search", o.line_search, "[solver]");
    o.extrapolate = r.boolean(t, "extrapolate", o.extrapolate, "[solver]");
    o.retry_from_last_equilibrium =
        r.boolean(t, "retry_from_last_equilibrium", o.retry_from_last_equilibrium, "[solver]");
    o.tangent_predictor = r.boolean(t, "tangent_predictor", o.tangent_predictor, "[solver]");
    o.quadratic_extrapolation =
        r.boolean(t, "quadratic_extrapolation", o.quadratic_extrapolation, "[solver]");
    o.verbose = r.boolean(t, "verbose", o.verbose, "[solver]");
    o.secant_attempt_iterations =
        r.integer(t, "secant_attempt_iterations", o.secant_attempt_iterations, "[solver]");
    if (o.secant_attempt_iterations < 0)
      r.fail(t.get("secant_attempt_iterations"),
             "[solver].secant_attempt_iterations must be >= 0 (0: max_newton_iterations)");
    o.stagnation_iterations = r.integer(t, "stagnation_iterations", o.stagnation_iterations, "[solver]");
    if (o.stagnation_iterations < 0)
      r.fail(t.get("stagnation_iterations"), "[solver].stagnation_iterations must be >= 0 (0: off)");
    o.crawl_window = r.integer(t, "crawl_window", o.crawl_window, "[solver]");
    if (o.crawl_window < 0) r.fail(t.get("crawl_window"), "[solver].crawl_window must be >= 0 (0: off)");
    o.pseudo_transient = r.boolean(t, "pseudo_transient", o.pseudo_transient, "[solver]");
    if (t.get("max_hinge_step_deg"))
      o.max_hinge_step = r.positive(t, "max_hinge_step_deg", "[solver]") * M_PI / 180.0;
    if (t.get("max_turn_per_increment_deg"))
      o.max_turn_per_increment = r.positive(t, "max_turn_per_increment_deg", "[solver]") * M_PI / 180.0;
    o.pseudo_transient_sticky =
        r.boolean(t, "pseudo_transient_sticky", o.pseudo_transient_sticky, "[solver]");
    o.reuse_factorization = r.boolean(t, "reuse_factorization", o.reuse_factorization, "[solver]");
    o.forcing_max = r.number_or(t, "forcing_max", o.forcing_max, "[solver]");
    if (!(o.forcing_max >= 0.0 && o.forcing_max < 1.0))
      r.fail(t.get("forcing_max"), "[solver].forcing_max must be in [0, 1) (0: exact linear solves)");
    o.shifted_after_indefinite =
        r.integer(t, "shifted_after_indefinite", o.shifted_after_indefinite, "[solver]");
    if (o.shifted_after_indefinite < 0)
      r.fail(t.get("shifted_after_indefinite"), "[solver].shifted_after_indefinite must be >= 0");
    o.regularize_pivots = r.boolean(t, "regularize_pivots", o.regularize_pivots, "[solver]");
    o.max_regularized_pivots =
        r.integer(t, "max_regularized_pivots", o.max_regularized_pivots, "[solver]");
    if (o.max_regularized_pivots < 1)
      r.fail(t.get("max_regularized_pivots"), "[solver].max_regularized_pivots must be >= 1");
    o.energy_line_search = r.number_or(t, "energy_line_search", o.energy_line_search, "[solver]");
    if (!(o.energy_line_search >= 0.0))
      r.fail(t.get("energy_line_search"), "[solver].energy_line_search must be >= 0 (0: off)");
    o.stall_acceptance = r.number_or(t, "stall_acceptance", o.stall_acceptance, "[solver]");
    if (o.stall_acceptance < 0.0 || (o.stall_acceptance > 0.0 && o.stall_acceptance < 1.0))
      r.fail(t.get("stall_acceptance"), "[solver].stall_acceptance must be >= 1 (0: off)");
    o.chord_below = r.number_or(t, "chord_below", o.chord_below, "[solver]");
    if (!(o.chord_below >= 0.0)) r.fail(t.get("chord_below"), "[solver].chord_below must be >= 0 (0: off)");
    o.divergence_factor = r.number_or(t, "divergence_factor", o.divergence_factor, "[solver]");
    if (o.divergence_factor < 0.0 || (o.divergence_factor > 0.0 && o.divergence_factor <= 1.0))
      r.fail(t.get("divergence_factor"), "[solver].divergence_factor must be > 1 (0: off)");
    o.assembly_threads = r.integer(t, "assembly_threads", o.assembly_threads, "[solver]");
    if (o.assembly_threads < 0)
      r.fail(t.get("assembly_threads"), "[solver].assembly_threads must be >= 0 (0: one per core)");
    if (t.get("pseudo_transient_shift"))
      o.pseudo_transient_shift = r.positive(t, "pseudo_transient_shift", "[solver]");
    o.pseudo_transient_iterations =
        r.integer(t, "pseudo_transient_iterations", o.pseudo_transient_iterations, "[solver]");
    if (o.pseudo_transient_iterations < 1)
      r.fail(t.get("pseudo_transient_iterations"), "[solver].pseudo_transient_iterations must be >= 1");
    if (t.get("pseudo_transient_decay")) {
      o.pseudo_transient_decay = r.positive(t, "pseudo_transient_decay", "[solver]");
      if (o.pseudo_transient_decay > 1.0)
        r.fail(t.get("pseudo_transient_decay"), "[solver].pseudo_transient_decay must be in (0, 1]");
    }
  }
  try {
    validate(p);
  } catch (const std::exception& e) {
    throw std::invalid_argument(path.string() + ": " + e.what());
  }
  return out;
}

ProblemFile read_problem_file(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw std::invalid_argument(path.string() + ": cannot open the problem file");
  std::stringstream ss;
  ss << in.rdbuf();
  return parse_problem(ss.str(), path);
}

}  // namespace prestretch::fe
