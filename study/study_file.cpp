#include "study/study_file.hpp"

#include <algorithm>
#include <cmath>
#include <fstream>
#include <set>
#include <sstream>
#include <toml++/toml.h>

#include "doe/sampling.hpp"
#include "fe_backend/registry.hpp"

namespace prestretch::study {
namespace fs = std::filesystem;

namespace {

// Reads one TOML table, checking each key once; finish() rejects the keys nobody asked for.
class Section {
 public:
  Section(const toml::table& table, std::string path, const std::string& file)
      : table_(table), path_(std::move(path)), file_(file) {}

  [[noreturn]] void fail(const toml::node* node, const std::string& message) const {
    std::ostringstream s;
    s << file_;
    const auto& src = node ? node->source() : table_.source();
    if (src.begin.line > 0) s << ":" << src.begin.line << ":" << src.begin.column;
    s << ": " << message;
    throw StudyFileError(s.str());
  }

  std::string key_name(const std::string& key) const { return path_.empty() ? key : path_ + "." + key; }

  const toml::node* get(const std::string& key) {
    seen_.insert(key);
    return table_.get(key);
  }

  std::optional<std::string> string(const std::string& key) {
    const auto* n = get(key);
    if (!n) return std::nullopt;
    if (!n->is_string()) fail(n, "'" + key_name(key) + "' must be a string");
    return n->as_string()->get();
  }
  std::optional<double> number(const std::string& key) {
    const auto* n = get(key);
    if (!n) return std::nullopt;
    if (!n->is_number()) fail(n, "'" + key_name(key) + "' must be a number");
    const double v = n->is_integer() ? static_cast<double>(n->as_integer()->get()) : n->as_floating_point()->get();
    if (!std::isfinite(v)) fail(n, "'" + key_name(key) + "' must be finite");
    return v;
  }
  std::optional<std::int64_t> integer(const std::string& key) {
    const auto* n = get(key);
    if (!n) return std::nullopt;
    if (!n->is_integer()) fail(n, "'" + key_name(key) + "' must be an integer");
    return n->as_integer()->get();
  }
  std::optional<bool> boolean(const std::string& key) {
    const auto* n = get(key);
    if (!n) return std::nullopt;
    if (!n->is_boolean()) fail(n, "'" + key_name(key) + "' must be true or false");
    return n->as_boolean()->get();
  }
  std::optional<std::vector<std::string>> strings(const std::string& key) {
    const auto* n = get(key);
    if (!n) return std::nullopt;
    if (!n->is_array()) fail(n, "'" + key_name(key) + "' must be an array of strings");
    std::vector<std::string> out;
    for (const auto& e : *n->as_array()) {
      if (!e.is_string()) fail(&e, "'" + key_name(key) + "' must be an array of strings");
      out.push_back(e.as_string()->get());
    }
    return out;
  }
  const toml::table* table(const std::string& key) {
    const auto* n = get(key);
    if (!n) return nullptr;
    if (!n->is_table()) fail(n, "'" + key_name(key) + "' must be a table");
    return n->as_table();
  }

  void finish() const {
    for (const auto& [k, v] : table_)
      if (!seen_.count(std::string(k.str())))
        fail(&v, "unknown key '" + key_name(std::string(k.str())) + "'");
  }

  // Keys in the order they appear in the file (toml++ keeps a sorted map).
  std::vector<std::pair<std::string, const toml::node*>> in_file_order() const {
    std::vector<std::pair<std::string, const toml::node*>> out;
    for (const auto& [k, v] : table_) out.emplace_back(std::string(k.str()), &v);
    std::sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
      const auto& sa = a.second->source().begin;
      const auto& sb = b.second->source().begin;
      return sa.line != sb.line ? sa.line < sb.line : sa.column < sb.column;
    });
    return out;
  }

  const toml::table& raw() const { return table_; }

 private:
  const toml::table& table_;
  std::string path_;
  const std::string& file_;
  std::set<std::string> seen_;
};

std::uint64_t fnv1a(const std::string& s) {
  std::uint64_t h = 1469598103934665603ull;
  for (unsigned char c : s) {
    h ^= c;
    h *= 1099511628211ull;
  }
  return h;
}

fs::path resolve(const fs::path& base, const std::string& p) {
  fs::path path(p);
  return path.is_absolute() ? path : (base / path).lexically_normal();
}

double finite_number(Section& s, const toml::node* n, const std::string& what) {
  if (!n->is_number()) s.fail(n, what + " must be a number");
  const double v = n->is_integer() ? static_cast<double>(n->as_integer()->get()) : n->as_floating_point()->get();
  if (!std::isfinite(v)) s.fail(n, what + " must be finite");
  return v;
}

}  // namespace

nlohmann::json StudyDefinition::identity() const {
  nlohmann::json j;
  for (const auto& v : variables) j["variables"].push_back({v.name, v.lower, v.upper});
  j["responses"] = responses;
  j["doe"] = {{"method", doe.method}, {"points", doe.points}, {"seed", doe.seed},
              {"augment", doe.augment.string()}};
  nlohmann::json b{{"type", backend.type}, {"spec", backend.spec}};
  // Only when the spec relies on a default that changed, so that the fingerprints of studies
  // begun before the change stay what they were.
  if (const std::string revision = fe_backend::model_revision(backend.spec); !revision.empty())
    b["model_revision"] = revision;
  if (backend.type == "command") {
    const auto& c = backend.command;
    std::vector<std::string> templates, files;
    for (const auto& t : c.templates) templates.push_back(t.string());
    for (const auto& f : c.files) files.push_back(f.string());
    b["command"] = {{"argv", c.command}, {"shell", c.shell}, {"templates", templates}, {"files", files},
                    {"constants", c.constants}, {"output", c.output.string()},
                    {"format", static_cast<int>(c.format)}, {"regex", c.regex}};
  }
  j["backend"] = b;
  return j;
}

std::string StudyDefinition::fingerprint() const {
  char buf[17];
  std::snprintf(buf, sizeof buf, "%016llx", static_cast<unsigned long long>(fnv1a(identity().dump())));
  return buf;
}

nlohmann::json StudyDefinition::to_json() const {
  nlohmann::json j = identity();
  j["name"] = name;
  j["file"] = file.string();
  j["output"] = output.string();
  for (const auto& t : targets) j["targets"].push_back({{"response", t.response}, {"value", t.value}, {"weight", t.weight}});
  for (const auto& c : constraints) {
    nlohmann::json cj{{"response", c.response}};
    if (c.lower) cj["lower"] = *c.lower;
    if (c.upper) cj["upper"] = *c.upper;
    j["constraints"].push_back(cj);
  }
  j["surrogate"] = {{"anisotropic", surrogate.anisotropic}, {"smoothing", surrogate.smoothing}};
  j["sobol"] = {{"enabled", sobol.enabled}, {"samples", sobol.samples}, {"bootstrap", sobol.bootstrap},
                {"confidence", sobol.confidence}, {"seed", sobol.seed}};
  j["optimizer"] = {{"starts", optimizer.starts}, {"seed", optimizer.seed}, {"near_optimal", optimizer.near_optimal},
                    {"near_optimal_samples", optimizer.near_optimal_samples}};
  j["verification"] = {{"tolerance", verification.tolerance}, {"budget", verification.budget},
                       {"rerun_closest", verification.rerun_closest}};
  j["run"] = {{"jobs", run.jobs}, {"max_attempts", run.max_attempts}};
  return j;
}

StudyDefinition parse_study(const std::string& text, const fs::path& source_name, const fs::path& base_dir) {
  const std::string file = source_name.string();
  toml::table root;
  try {
    root = toml::parse(text, file);
  } catch (const toml::parse_error& e) {
    std::ostringstream s;
    s << file << ":" << e.source().begin.line << ":" << e.source().begin.column << ": " << e.description();
    throw StudyFileError(s.str());
  }
  StudyDefinition st;
  st.file = fs::absolute(source_name);
  Section top(root, "", file);

  // [study]
  if (const auto* t = top.table("study")) {
    Section s(*t, "study", file);
    st.name = s.string("name").value_or("");
    st.output = resolve(base_dir, s.string("output").value_or("study-output"));
    st.responses = s.strings("responses").value_or(std::vector<std::string>{});
    s.finish();
  } else {
    st.output = resolve(base_dir, "study-output");
  }
  if (st.name.empty()) st.name = source_name.stem().string();

  // [variables] name = [lower, upper] | { lower = .., upper = .. }, in file order
  if (const auto* t = top.table("variables")) {
    Section s(*t, "variables", file);
    for (const auto& [name, node] : s.in_file_order()) {
      doe::Variable v{name, 0, 0};
      if (const auto* a = node->as_array()) {
        if (a->size() != 2) s.fail(node, "variable '" + name + "' must be [lower, upper]");
        v.lower = finite_number(s, a->get(0), "variable '" + name + "' lower bound");
        v.upper = finite_number(s, a->get(1), "variable '" + name + "' upper bound");
      } else if (const auto* vt = node->as_table()) {
        Section vs(*vt, "variables." + name, file);
        auto lo = vs.number("lower"), hi = vs.number("upper");
        if (!lo || !hi) vs.fail(node, "variable '" + name + "' needs lower and upper");
        v.lower = *lo;
        v.upper = *hi;
        vs.finish();
      } else {
        s.fail(node, "variable '" + name + "' must be [lower, upper] or { lower = .., upper = .. }");
      }
      if (!(v.lower < v.upper)) s.fail(node, "variable '" + name + "': lower bound must be below the upper bound");
      s.get(name);
      st.variables.push_back(v);
    }
    s.finish();
  }

  // [doe]
  if (const auto* t = top.table("doe")) {
    Section s(*t, "doe", file);
    st.doe.method = s.string("method").value_or(st.doe.method);
    try {
      doe::parse_method(st.doe.method);
    } catch (const std::exception& e) {
      s.fail(s.get("method") ? s.get("method") : t, e.what());
    }
    if (auto p = s.integer("points")) {
      if (*p < 0 || *p > 10000000) s.fail(s.get("points"), "'doe.points' must be between 0 and 10^7");
      st.doe.points = static_cast<int>(*p);
    }
    if (auto seed = s.integer("seed")) {
      if (*seed < 0) s.fail(s.get("seed"), "'doe.seed' must be non-negative");
      st.doe.seed = static_cast<std::uint64_t>(*seed);
    }
    if (auto a = s.string("augment")) st.doe.augment = resolve(base_dir, *a);
    s.finish();
  }

  // [backend]
  if (const auto* t = top.table("backend")) {
    Section s(*t, "backend", file);
    const auto type = s.string("type");
    if (!type) s.fail(t, "'backend.type' is required (analytic, command, batch, model, arm)");
    st.backend.type = *type;
    static const std::set<std::string> types{"analytic", "command", "batch", "model", "arm"};
    if (!types.count(*type)) s.fail(s.get("type"), "unknown backend type '" + *type + "' (analytic, command, batch, model, arm)");
    st.backend.sleep_seconds = s.number("sleep").value_or(0.0);
    if (st.backend.sleep_seconds < 0) s.fail(s.get("sleep"), "'backend.sleep' must be >= 0");
    if (*type == "command") {
      auto& c = st.backend.command;
      auto cmd = s.strings("command");
      if (!cmd || cmd->empty()) s.fail(t, "'backend.command' (an array: program and arguments) is required");
      c.command = *cmd;
      c.shell = s.boolean("shell").value_or(false);
      for (const auto& p : s.strings("templates").value_or(std::vector<std::string>{})) {
        c.templates.push_back(resolve(base_dir, p));
        if (!fs::is_regular_file(c.templates.back())) s.fail(s.get("templates"), "template '" + c.templates.back().string() + "' not found");
      }
      for (const auto& p : s.strings("files").value_or(std::vector<std::string>{})) {
        c.files.push_back(resolve(base_dir, p));
        if (!fs::exists(c.files.back())) s.fail(s.get("files"), "file '" + c.files.back().string() + "' not found");
      }
      if (const auto* ct = s.table("constants")) {
        Section cs(*ct, "backend.constants", file);
        for (const auto& [k, node] : cs.in_file_order()) {
          cs.get(k);
          if (node->is_string()) c.constants[k] = node->as_string()->get();
          else if (node->is_number()) c.constants[k] = fe_backend::format_full_precision(finite_number(cs, node, k));
          else cs.fail(node, "constant '" + k + "' must be a string or a number");
        }
      }
      c.output = s.string("output").value_or("responses.txt");
      if (auto f = s.string("format")) {
        try {
          c.format = fe_backend::parse_output_format(*f);
        } catch (const std::exception& e) {
          s.fail(s.get("format"), e.what());
        }
      }
      c.regex = s.string("regex").value_or("");
      if (c.format == fe_backend::OutputFormat::regex && c.regex.empty())
        s.fail(t, "'backend.regex' is required with format = \"regex\"");
      c.timeout_seconds = s.number("timeout").value_or(0.0);
      c.keep_work_dirs = s.boolean("keep_work_dirs").value_or(true);
      // The command itself is resolved against the study file's folder when it is a relative path.
      if (!c.shell && c.command[0].find('/') != std::string::npos && fs::path(c.command[0]).is_relative())
        c.command[0] = resolve(base_dir, c.command[0]).string();
    } else {
      auto spec = s.string("spec");
      auto fn = s.string("function");
      if (*type == "analytic") {
        if (!spec && !fn) s.fail(t, "analytic backend: give 'function' (ishigami, friedman, sobol-g:a=...) or 'spec'");
        st.backend.spec = spec ? *spec : "analytic:" + *fn;
      } else {
        if (!spec) s.fail(t, "'backend.spec' is required for type '" + *type + "'");
        st.backend.spec = *spec;
      }
    }
    s.finish();
  } else {
    top.fail(nullptr, "a [backend] table is required");
  }

  // [targets] r = 0.519 | r = { value = 0.519, weight = 1 }
  if (const auto* t = top.table("targets")) {
    Section s(*t, "targets", file);
    for (const auto& [name, node] : s.in_file_order()) {
      s.get(name);
      Target target{name, 0, 1};
      if (node->is_number()) {
        target.value = finite_number(s, node, "target '" + name + "'");
      } else if (const auto* tt = node->as_table()) {
        Section ts(*tt, "targets." + name, file);
        auto v = ts.number("value");
        if (!v) ts.fail(node, "target '" + name + "' needs a value");
        target.value = *v;
        target.weight = ts.number("weight").value_or(1.0);
        if (!(target.weight > 0)) ts.fail(ts.get("weight"), "target weight must be positive");
        ts.finish();
      } else {
        s.fail(node, "target '" + name + "' must be a number or { value = .., weight = .. }");
      }
      st.targets.push_back(target);
    }
    s.finish();
  }

  // [constraints] m_e = { lower = .., upper = .. }
  if (const auto* t = top.table("constraints")) {
    Section s(*t, "constraints", file);
    for (const auto& [name, node] : s.in_file_order()) {
      s.get(name);
      const auto* ct = node->as_table();
      if (!ct) s.fail(node, "constraint '" + name + "' must be { lower = .., upper = .. }");
      Section cs(*ct, "constraints." + name, file);
      Constraint c{name, cs.number("lower"), cs.number("upper")};
      if (!c.lower && !c.upper) cs.fail(node, "constraint '" + name + "' needs lower and/or upper");
      if (c.lower && c.upper && !(*c.lower <= *c.upper)) cs.fail(node, "constraint '" + name + "': lower > upper");
      cs.finish();
      st.constraints.push_back(c);
    }
    s.finish();
  }

  if (const auto* t = top.table("surrogate")) {
    Section s(*t, "surrogate", file);
    st.surrogate.anisotropic = s.boolean("anisotropic").value_or(false);
    st.surrogate.smoothing = s.boolean("smoothing").value_or(false);
    s.finish();
  }
  if (const auto* t = top.table("sobol")) {
    Section s(*t, "sobol", file);
    st.sobol.enabled = s.boolean("enabled").value_or(true);
    if (auto n = s.integer("samples")) {
      if (*n < 64 || *n > 10000000) s.fail(s.get("samples"), "'sobol.samples' must be between 64 and 10^7");
      st.sobol.samples = static_cast<int>(*n);
    }
    if (auto n = s.integer("bootstrap")) {
      if (*n < 0 || *n > 100000) s.fail(s.get("bootstrap"), "'sobol.bootstrap' must be between 0 and 100000");
      st.sobol.bootstrap = static_cast<int>(*n);
    }
    if (auto c = s.number("confidence")) {
      if (!(*c > 0 && *c < 1)) s.fail(s.get("confidence"), "'sobol.confidence' must be in (0, 1)");
      st.sobol.confidence = *c;
    }
    if (auto seed = s.integer("seed")) st.sobol.seed = static_cast<std::uint64_t>(*seed);
    s.finish();
  }
  if (const auto* t = top.table("optimizer")) {
    Section s(*t, "optimizer", file);
    if (auto n = s.integer("starts")) {
      if (*n < 1 || *n > 10000) s.fail(s.get("starts"), "'optimizer.starts' must be between 1 and 10000");
      st.optimizer.starts = static_cast<int>(*n);
    }
    if (auto seed = s.integer("seed")) st.optimizer.seed = static_cast<std::uint64_t>(*seed);
    if (auto v = s.number("near_optimal")) {
      if (*v < 0) s.fail(s.get("near_optimal"), "'optimizer.near_optimal' must be >= 0");
      st.optimizer.near_optimal = *v;
    }
    if (auto n = s.integer("near_optimal_samples")) {
      if (*n < 0 || *n > 10000000) s.fail(s.get("near_optimal_samples"), "'optimizer.near_optimal_samples' out of range");
      st.optimizer.near_optimal_samples = static_cast<int>(*n);
    }
    s.finish();
  }
  if (const auto* t = top.table("verification")) {
    Section s(*t, "verification", file);
    if (auto v = s.number("tolerance")) {
      if (!(*v > 0)) s.fail(s.get("tolerance"), "'verification.tolerance' must be positive");
      st.verification.tolerance = *v;
    }
    if (auto n = s.integer("budget")) {
      if (*n < 0 || *n > 100000) s.fail(s.get("budget"), "'verification.budget' must be between 0 and 100000");
      st.verification.budget = static_cast<int>(*n);
    }
    if (auto n = s.integer("rerun_closest")) {
      if (*n < 0 || *n > 1000) s.fail(s.get("rerun_closest"), "'verification.rerun_closest' must be between 0 and 1000");
      st.verification.rerun_closest = static_cast<int>(*n);
    }
    s.finish();
  }
  if (const auto* t = top.table("run")) {
    Section s(*t, "run", file);
    if (auto n = s.integer("jobs")) {
      if (*n < 0 || *n > 4096) s.fail(s.get("jobs"), "'run.jobs' must be between 0 and 4096");
      st.run.jobs = static_cast<int>(*n);
    }
    if (auto n = s.integer("max_attempts")) {
      if (*n < 1 || *n > 100) s.fail(s.get("max_attempts"), "'run.max_attempts' must be between 1 and 100");
      st.run.max_attempts = static_cast<int>(*n);
    }
    s.finish();
  }
  top.finish();

  // Consistency across sections.
  try {
    if (!st.variables.empty()) doe::validate(st.variables);
  } catch (const std::exception& e) {
    top.fail(root.get("variables"), e.what());
  }
  if (st.backend.type == "command") {
    if (st.responses.empty() && !st.backend.command.responses.empty()) st.responses = st.backend.command.responses;
    if (st.responses.empty()) top.fail(root.get("study"), "'study.responses' must name what the command backend reads");
    st.backend.command.responses = st.responses;
    st.backend.command.work_root = st.output / "work";
    if (st.variables.empty()) top.fail(nullptr, "a command backend needs a [variables] table");
  }
  std::set<std::string> names;
  for (const auto& v : st.variables) names.insert(v.name);
  auto known_response = [&](const std::string& r) {
    return st.responses.empty() || std::find(st.responses.begin(), st.responses.end(), r) != st.responses.end();
  };
  for (const auto& t : st.targets)
    if (!known_response(t.response))
      top.fail(root["targets"][t.response].node(), "target '" + t.response + "' is not one of study.responses");
  for (const auto& c : st.constraints)
    if (!known_response(c.response))
      top.fail(root["constraints"][c.response].node(), "constraint '" + c.response + "' is not one of study.responses");
  if (st.doe.points == 0 && st.doe.augment.empty())
    top.fail(root.get("doe"), "'doe.points' must be positive (or give doe.augment)");
  return st;
}

StudyDefinition definition_from_json(const nlohmann::json& j) {
  StudyDefinition st;
  st.name = j.value("name", "");
  st.file = j.value("file", "");
  st.output = j.value("output", "");
  for (const auto& v : j.value("variables", nlohmann::json::array()))
    st.variables.push_back({v.at(0).get<std::string>(), v.at(1).get<double>(), v.at(2).get<double>()});
  st.responses = j.value("responses", std::vector<std::string>{});
  if (j.contains("doe")) {
    st.doe.method = j["doe"].value("method", st.doe.method);
    st.doe.points = j["doe"].value("points", 0);
    st.doe.seed = j["doe"].value("seed", std::uint64_t{1});
    st.doe.augment = j["doe"].value("augment", "");
  }
  if (j.contains("backend")) {
    st.backend.type = j["backend"].value("type", "");
    st.backend.spec = j["backend"].value("spec", "");
  }
  for (const auto& t : j.value("targets", nlohmann::json::array()))
    st.targets.push_back({t.at("response"), t.at("value"), t.value("weight", 1.0)});
  for (const auto& c : j.value("constraints", nlohmann::json::array())) {
    Constraint k{c.at("response"), std::nullopt, std::nullopt};
    if (c.contains("lower")) k.lower = c["lower"].get<double>();
    if (c.contains("upper")) k.upper = c["upper"].get<double>();
    st.constraints.push_back(k);
  }
  if (j.contains("surrogate")) {
    st.surrogate.anisotropic = j["surrogate"].value("anisotropic", false);
    st.surrogate.smoothing = j["surrogate"].value("smoothing", false);
  }
  if (j.contains("sobol")) {
    const auto& s = j["sobol"];
    st.sobol.enabled = s.value("enabled", true);
    st.sobol.samples = s.value("samples", st.sobol.samples);
    st.sobol.bootstrap = s.value("bootstrap", st.sobol.bootstrap);
    st.sobol.confidence = s.value("confidence", st.sobol.confidence);
    st.sobol.seed = s.value("seed", st.sobol.seed);
  }
  if (j.contains("optimizer")) {
    const auto& o = j["optimizer"];
    st.optimizer.starts = o.value("starts", st.optimizer.starts);
    st.optimizer.seed = o.value("seed", st.optimizer.seed);
    st.optimizer.near_optimal = o.value("near_optimal", st.optimizer.near_optimal);
    st.optimizer.near_optimal_samples = o.value("near_optimal_samples", st.optimizer.near_optimal_samples);
  }
  if (j.contains("verification")) {
    const auto& v = j["verification"];
    st.verification.tolerance = v.value("tolerance", st.verification.tolerance);
    st.verification.budget = v.value("budget", st.verification.budget);
    st.verification.rerun_closest = v.value("rerun_closest", st.verification.rerun_closest);
  }
  if (j.contains("run")) {
    st.run.jobs = j["run"].value("jobs", 0);
    st.run.max_attempts = j["run"].value("max_attempts", 2);
  }
  return st;
}

StudyDefinition load_study(const fs::path& file) {
  std::ifstream in(file, std::ios::binary);
  if (!in) throw StudyFileError(file.string() + ": cannot read the study file");
  std::ostringstream s;
  s << in.rdbuf();
  const fs::path abs = fs::absolute(file);
  return parse_study(s.str(), file, abs.parent_path());
}

}  // namespace prestretch::study
