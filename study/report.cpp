#include "study/report.hpp"

#include <spawn.h>
#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <fcntl.h>
#include <limits>
#include <numeric>
#include <sstream>

#include "doe/table.hpp"

extern char** environ;

namespace prestretch::study {
namespace fs = std::filesystem;
using fe_backend::NamedValues;

namespace {

std::string num(double v) {
  if (!std::isfinite(v)) return "";
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.17g", v);
  return buf;
}

std::string short_num(double v) {
  if (!std::isfinite(v)) return "–";
  char buf[40];
  std::snprintf(buf, sizeof buf, "%.5g", v);
  return buf;
}

// A response or variable name as a file name part.
std::string file_part(const std::string& name) {
  std::string out;
  for (char c : name) out += (std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_') ? c : '_';
  return out.empty() ? "_" : out;
}

std::string csv_field(const std::string& s) {
  if (s.find_first_of(",\"\n") == std::string::npos) return s;
  std::string out = "\"";
  for (char c : s) out += c == '"' ? std::string("\"\"") : std::string(1, c);
  return out + "\"";
}

std::string html(const std::string& s) {
  std::string out;
  for (char c : s) {
    switch (c) {
      case '<': out += "&lt;"; break;
      case '>': out += "&gt;"; break;
      case '&': out += "&amp;"; break;
      case '"': out += "&quot;"; break;
      default: out += c;
    }
  }
  return out;
}

// gnuplot string literal in single quotes ('' is a quote inside).
std::string gp_quote(const std::string& s) {
  std::string out = "'";
  for (char c : s) out += c == '\'' ? std::string("''") : std::string(1, c);
  return out + "'";
}

// Runs `gnuplot SCRIPT` in dir without a shell; its output goes to gnuplot.log.
bool run_gnuplot(const fs::path& dir, const std::string& script, std::string& error) {
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  const std::string log = (dir / "gnuplot.log").string();
  const std::string dir_s = dir.string();
  posix_spawn_file_actions_addchdir_np(&actions, dir_s.c_str());  // the scripts name their files relative to dir
  posix_spawn_file_actions_addopen(&actions, 1, log.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&actions, 1, 2);
  std::string prog = "gnuplot", path = (dir / script).string();
  char* argv[] = {prog.data(), path.data(), nullptr};
  pid_t pid = 0;
  const int rc = posix_spawnp(&pid, "gnuplot", &actions, nullptr, argv, environ);
  posix_spawn_file_actions_destroy(&actions);
  if (rc != 0) {
    error = "gnuplot could not be started (" + std::string(std::strerror(rc)) + "): no PNG plots";
    return false;
  }
  int status = 0;
  waitpid(pid, &status, 0);
  if (!WIFEXITED(status) || WEXITSTATUS(status) != 0) {
    error = "gnuplot failed on " + path + " (see " + log + ")";
    return false;
  }
  return true;
}

Eigen::VectorXd unit_of(const NamedValues& v, const std::vector<doe::Variable>& vars) {
  Eigen::VectorXd u(static_cast<Eigen::Index>(vars.size()));
  for (std::size_t j = 0; j < vars.size(); ++j)
    u(static_cast<Eigen::Index>(j)) = (v.at(vars[j].name) - vars[j].lower) / (vars[j].upper - vars[j].lower);
  return u;
}

Eigen::VectorXd physical_of(const Eigen::VectorXd& u, const std::vector<doe::Variable>& vars) {
  Eigen::VectorXd x(u.size());
  for (Eigen::Index j = 0; j < u.size(); ++j)
    x(j) = vars[static_cast<std::size_t>(j)].lower + u(j) * (vars[static_cast<std::size_t>(j)].upper - vars[static_cast<std::size_t>(j)].lower);
  return x;
}

}  // namespace

ReportSummary write_report(const fs::path& output_dir, const StudyDefinition& def, const std::vector<PointRecord>& points,
                           Analysis& a) {
  ReportSummary out;
  const fs::path rdir = output_dir / "report";
  fs::create_directories(rdir);
  auto write = [&](const fs::path& p, const std::string& text) {
    doe::write_file_atomic(p, text);
    out.files.push_back(p);
  };
  const auto& vars = def.variables;
  const int d = static_cast<int>(vars.size());
  std::vector<std::string> plots;  // gnuplot scripts to run
  std::vector<std::string> images;

  // points.csv and failed.csv
  {
    std::ostringstream s, f;
    s << "id,stage,iteration,status,attempts";
    for (const auto& v : vars) s << "," << csv_field(v.name);
    for (const auto& r : def.responses) s << "," << csv_field(r);
    s << ",wall_seconds,host\n";
    f << "id,stage,iteration,attempts,message\n";
    for (const auto& p : points) {
      s << p.id << "," << p.stage << "," << p.iteration << "," << to_string(p.status) << "," << p.attempts;
      for (const auto& v : vars) s << "," << (p.values.count(v.name) ? num(p.values.at(v.name)) : "");
      for (const auto& r : def.responses) s << "," << (p.responses.count(r) ? num(p.responses.at(r)) : "");
      s << "," << num(p.wall_seconds) << "," << csv_field(p.host) << "\n";
      if (p.status == PointStatus::failed)
        f << p.id << "," << p.stage << "," << p.iteration << "," << p.attempts << "," << csv_field(p.message) << "\n";
    }
    write(rdir / "points.csv", s.str());
    write(rdir / "failed.csv", f.str());
  }

  // accuracy.csv, fe_vs_surrogate_<r>.csv (+ plot)
  {
    std::ostringstream s;
    s << "response,points,r2,rms,rms_rel,max_abs_error,loo_rms,loo_r2,loo_max_abs_error,shape,ridge\n";
    for (const auto& f : a.fits) {
      const auto& q = f.accuracy;
      s << csv_field(f.response) << "," << q.n_points << "," << num(q.r2) << "," << num(q.rms) << "," << num(q.rms_rel) << ","
        << num(q.max_abs_error) << "," << num(q.loo_rms) << "," << num(q.loo_r2) << "," << num(q.loo_max_abs_error) << ","
        << num(q.shape) << "," << num(q.ridge) << "\n";
      std::ostringstream c;
      c << "id,observed,fitted,loo_predicted\n";
      for (Eigen::Index i = 0; i < q.observed.size(); ++i)
        c << f.point_ids[static_cast<std::size_t>(i)] << "," << num(q.observed(i)) << ","
          << num(i < q.fitted.size() ? q.fitted(i) : NAN) << "," << num(i < q.loo_predicted.size() ? q.loo_predicted(i) : NAN)
          << "\n";
      const std::string base = "fe_vs_surrogate_" + file_part(f.response);
      write(rdir / (base + ".csv"), c.str());
      std::ostringstream g;
      g << "set terminal pngcairo size 640,560\nset output " << gp_quote(base + ".png") << "\n"
        << "set datafile separator ','\nset datafile columnheaders\nset size ratio -1\nset grid\n"
        << "set title " << gp_quote("backend vs surrogate (leave-one-out): " + f.response) << "\n"
        << "set xlabel " << gp_quote("backend " + f.response) << "\nset ylabel "
        << gp_quote("surrogate " + f.response + " (LOO)") << "\nset key top left\n"
        << "plot " << gp_quote(base + ".csv") << " using 2:4 with points pt 7 ps 0.8 title 'design points', "
        << "x with lines lw 2 title '1:1'\n";
      write(rdir / (base + ".gp"), g.str());
      plots.push_back(base + ".gp");
      images.push_back(base + ".png");
    }
    write(rdir / "accuracy.csv", s.str());
  }

  // sobol_<r>.csv (+ bar plot with CIs)
  for (const auto& [r, idx] : a.sobol) {
    std::ostringstream s;
    s << "variable,first,first_lo,first_hi,total,total_lo,total_hi,share_first,share_total\n";
    for (std::size_t i = 0; i < idx.names.size(); ++i) {
      const auto k = static_cast<Eigen::Index>(i);
      auto lo_hi = [&](const Eigen::MatrixXd& ci, double v, int c) {
        return std::isfinite(ci(k, c)) ? ci(k, c) : v;
      };
      s << csv_field(idx.names[i]) << "," << num(idx.first(k)) << "," << num(lo_hi(idx.first_ci, idx.first(k), 0)) << ","
        << num(lo_hi(idx.first_ci, idx.first(k), 1)) << "," << num(idx.total(k)) << ","
        << num(lo_hi(idx.total_ci, idx.total(k), 0)) << "," << num(lo_hi(idx.total_ci, idx.total(k), 1)) << ","
        << num(idx.shares_first(k)) << "," << num(idx.shares_total(k)) << "\n";
    }
    const std::string base = "sobol_" + file_part(r);
    write(rdir / (base + ".csv"), s.str());
    std::ostringstream g;
    g << "set terminal pngcairo size 720,480\nset output " << gp_quote(base + ".png") << "\n"
      << "set datafile separator ','\nset datafile columnheaders\nset grid ytics\n"
      << "set title " << gp_quote("Sobol indices of " + r + " (" + short_num(idx.confidence * 100) + "% bootstrap CI)")
      << "\nset style data histogram\nset style histogram errorbars gap 2 lw 1\nset style fill solid 0.6 border -1\n"
      << "set yrange [*<0:*]\nset ylabel 'index'\n"
      << "plot " << gp_quote(base + ".csv") << " using 2:3:4:xtic(1) title 'first order S_i', '' using 5:6:7 title 'total T_i'\n";
    write(rdir / (base + ".gp"), g.str());
    plots.push_back(base + ".gp");
    images.push_back(base + ".png");
  }

  // The point the curves and maps go through: the optimum, else the centre of the box.
  Eigen::VectorXd centre = Eigen::VectorXd::Constant(d, 0.5);
  if (a.optimum && !a.optimum->best.empty()) centre = unit_of(NamedValues(a.optimum->best.begin(), a.optimum->best.end()), vars);

  // 1-D curves through the optimum: one file per response, one column per variable swept.
  const int n_curve = 101;
  for (const auto& f : a.fits) {
    std::ostringstream s;
    s << "t";
    for (const auto& v : vars) s << "," << csv_field(v.name);
    s << "\n";
    for (int i = 0; i < n_curve; ++i) {
      const double t = i / double(n_curve - 1);
      s << num(t);
      for (int j = 0; j < d; ++j) {
        Eigen::VectorXd u = centre;
        u(j) = t;
        s << "," << num(f.model.predict(physical_of(u, vars)));
      }
      s << "\n";
    }
    const std::string base = "curves_" + file_part(f.response);
    write(rdir / (base + ".csv"), s.str());
    std::ostringstream g;
    g << "set terminal pngcairo size 720,480\nset output " << gp_quote(base + ".png") << "\n"
      << "set datafile separator ','\nset datafile columnheaders\nset grid\nset key outside right\n"
      << "set title " << gp_quote("surrogate " + f.response + " along each variable through the optimum") << "\n"
      << "set xlabel 'variable scaled to its bounds [0, 1]'\nset ylabel " << gp_quote(f.response) << "\n";
    for (const auto& t : def.targets)
      if (t.response == f.response) g << "set arrow from graph 0, first " << num(t.value) << " to graph 1, first " << num(t.value)
                                      << " nohead dt 2 lc rgb 'black'\n";
    g << "plot for [i=2:" << d + 1 << "] " << gp_quote(base + ".csv") << " using 1:i with lines lw 2 title columnhead(i)\n";
    write(rdir / (base + ".gp"), g.str());
    plots.push_back(base + ".gp");
    images.push_back(base + ".png");
  }

  // 2-D maps of the objective (or of the first response without targets) over the pairs of the
  // three dominant variables (largest total index of the first targeted response).
  if (!a.fits.empty() && d >= 2) {
    const std::string key = def.targets.empty() ? a.fits.front().response : def.targets.front().response;
    std::vector<int> order(static_cast<std::size_t>(d));
    std::iota(order.begin(), order.end(), 0);
    if (auto it = a.sobol.find(key); it != a.sobol.end())
      std::stable_sort(order.begin(), order.end(), [&](int x, int y) { return it->second.total(x) > it->second.total(y); });
    const int top = std::min(d, 3);
    const int n_map = 41;
    for (int p = 0; p < top; ++p)
      for (int q = p + 1; q < top; ++q) {
        const int i = order[static_cast<std::size_t>(p)], j = order[static_cast<std::size_t>(q)];
        std::ostringstream s;
        const std::string zname = def.targets.empty() ? key : "F";
        s << csv_field(vars[i].name) << "," << csv_field(vars[j].name) << "," << zname << "\n";
        for (int a1 = 0; a1 < n_map; ++a1) {
          for (int b1 = 0; b1 < n_map; ++b1) {
            Eigen::VectorXd u = centre;
            u(i) = a1 / double(n_map - 1);
            u(j) = b1 / double(n_map - 1);
            const Eigen::VectorXd x = physical_of(u, vars);
            double z = 0;
            if (def.targets.empty()) {
              z = a.fits.front().model.predict(x);
            } else {
              for (const auto& t : def.targets)
                if (const auto* f = a.fit(t.response)) z += t.weight * std::abs(f->model.predict(x) - t.value);
            }
            s << num(x(i)) << "," << num(x(j)) << "," << num(z) << "\n";
          }
          s << "\n";
        }
        const std::string base = "map_" + file_part(vars[i].name) + "_" + file_part(vars[j].name);
        write(rdir / (base + ".csv"), s.str());
        std::ostringstream g;
        g << "set terminal pngcairo size 640,560\nset output " << gp_quote(base + ".png") << "\n"
          << "set datafile separator ','\nset datafile columnheaders\nset view map\nset size ratio -1\n"
          << "set title " << gp_quote((def.targets.empty() ? "surrogate " + key : std::string("objective F (eq. 13)")) +
                                      " over " + vars[i].name + ", " + vars[j].name + " (others at the optimum)")
          << "\nset xlabel " << gp_quote(vars[i].name) << "\nset ylabel " << gp_quote(vars[j].name) << "\n"
          << "splot " << gp_quote(base + ".csv") << " using 1:2:3 with pm3d notitle";
        if (a.optimum)
          g << ", '-' using 1:2:(0) with points pt 7 ps 1.5 lc rgb 'white' title 'optimum'\nx,y\n"
            << num(physical_of(centre, vars)(i)) << "," << num(physical_of(centre, vars)(j)) << "\ne\n";
        else
          g << "\n";
        write(rdir / (base + ".gp"), g.str());
        plots.push_back(base + ".gp");
        images.push_back(base + ".png");
      }
  }

  // verification.csv (paper Table 6) and near_optimal.csv
  {
    std::ostringstream s;
    s << "iteration,point_id,status,f_sm,f_fm,verified";
    for (const auto& v : vars) s << "," << csv_field(v.name);
    for (const auto& r : def.responses) s << ",predicted_" << r << ",actual_" << r;
    s << "\n";
    for (const auto& v : a.verification) {
      s << v.iteration << "," << v.point_id << "," << v.status << "," << num(v.f_sm) << "," << num(v.f_fm) << ","
        << (v.verified ? 1 : 0);
      for (const auto& x : vars) s << "," << (v.point.count(x.name) ? num(v.point.at(x.name)) : "");
      for (const auto& r : def.responses)
        s << "," << (v.predicted.count(r) ? num(v.predicted.at(r)) : "") << "," << (v.actual.count(r) ? num(v.actual.at(r)) : "");
      s << "\n";
    }
    write(rdir / "verification.csv", s.str());
    std::ostringstream n;
    for (int j = 0; j < d; ++j) n << (j ? "," : "") << csv_field(vars[j].name);
    n << "\n";
    if (a.optimum)
      for (Eigen::Index i = 0; i < a.optimum->near_optimal.points.rows(); ++i) {
        for (Eigen::Index j = 0; j < a.optimum->near_optimal.points.cols(); ++j)
          n << (j ? "," : "") << num(a.optimum->near_optimal.points(i, j));
        n << "\n";
      }
    write(rdir / "near_optimal.csv", n.str());
  }

  // Per-load-step rotation θ of the verified optimum (paper Figs. 15-16), when the backend
  // reports steps in its diagnostics ({"steps": [{"name": .., "theta": ..}, ...]}, the arm models).
  if (!a.verification.empty()) {
    const auto& v = a.verification.back();
    for (const auto& p : points)
      if (p.id == v.point_id && p.diagnostics.is_object() && p.diagnostics.contains("steps") &&
          p.diagnostics["steps"].is_array()) {
        std::ostringstream c;
        c << "step,name,theta_deg\n";
        int k = 0;
        for (const auto& st : p.diagnostics["steps"]) {
          if (!st.is_object() || !st.contains("theta") || !st["theta"].is_number()) continue;
          ++k;
          c << k << "," << csv_field(st.value("name", std::string("step ") + std::to_string(k))) << ","
            << num(st["theta"].get<double>()) << "\n";
        }
        if (k == 0) break;
        write(rdir / "steps.csv", c.str());
        std::ostringstream g;
        g << "set terminal pngcairo size 720,480\nset output 'steps.png'\nset datafile separator ','\n"
          << "set datafile columnheaders\nset grid\nset title 'elbow angle per load step at the optimum (point "
          << p.id << ")'\nset ylabel 'theta (deg)'\nset xtics rotate by -30\n"
          << "plot 'steps.csv' using 1:3:xtic(2) with linespoints lw 2 pt 7 notitle\n";
        write(rdir / "steps.gp", g.str());
        plots.push_back("steps.gp");
        images.push_back("steps.png");
        break;
      }
  }

  // PNGs
  std::vector<std::string> made;
  for (std::size_t k = 0; k < plots.size(); ++k) {
    std::string error;
    if (run_gnuplot(rdir, plots[k], error)) {
      made.push_back(images[k]);
      out.files.push_back(rdir / images[k]);
    } else {
      out.warnings.push_back(error);
      if (error.find("could not be started") != std::string::npos) break;
    }
  }
  a.warnings.insert(a.warnings.end(), out.warnings.begin(), out.warnings.end());

  // report.json
  nlohmann::json j;
  j["study"] = def.to_json();
  j["fingerprint"] = def.fingerprint();
  int n_done = 0, n_failed = 0, n_pending = 0;
  for (const auto& p : points) {
    if (p.status == PointStatus::done) ++n_done;
    else if (p.status == PointStatus::failed) ++n_failed;
    else ++n_pending;
  }
  j["points"] = {{"total", points.size()}, {"done", n_done}, {"failed", n_failed}, {"pending", n_pending}};
  j["failed"] = nlohmann::json::array();
  for (const auto& p : points)
    if (p.status == PointStatus::failed)
      j["failed"].push_back({{"id", p.id}, {"stage", p.stage}, {"attempts", p.attempts}, {"message", p.message}});
  j["analysis"] = a.to_json();
  j["plots"] = made;
  write(output_dir / "report.json", j.dump(2, ' ', false, nlohmann::json::error_handler_t::replace) + "\n");

  // report.html
  std::ostringstream h;
  h << "<!DOCTYPE html>\n<html><head><meta charset=\"utf-8\"><title>" << html(def.name) << " — prestretch study</title>\n"
    << "<style>body{font-family:sans-serif;margin:2em;max-width:1100px}table{border-collapse:collapse;margin:1em 0}"
       "td,th{border:1px solid #bbb;padding:3px 8px;text-align:right}th{background:#eee}img{max-width:100%;margin:0.5em}"
       ".warn{color:#a00}</style></head><body>\n"
    << "<h1>Study " << html(def.name) << "</h1>\n<p>Fingerprint " << def.fingerprint() << "; " << points.size()
    << " points: " << n_done << " done, " << n_failed << " failed, " << n_pending << " pending. Metamodels trained on "
    << a.training_points << " points.</p>\n";
  if (!a.warnings.empty()) {
    h << "<h2>Warnings</h2><ul>";
    for (const auto& w : a.warnings) h << "<li class=\"warn\">" << html(w) << "</li>";
    h << "</ul>\n";
  }
  h << "<h2>Responses over the design points</h2>\n<table><tr><th>response</th><th>points</th><th>min</th>"
       "<th>median</th><th>max</th><th>target</th><th>below</th><th>above</th></tr>\n";
  for (const auto& r : a.ranges) {
    if (r.points == 0) continue;
    h << "<tr><td>" << html(r.response) << "</td><td>" << r.points << "</td><td>" << short_num(r.min) << "</td><td>"
      << short_num(r.median) << "</td><td>" << short_num(r.max) << "</td>";
    if (r.target)
      h << "<td>" << short_num(*r.target) << "</td><td>" << r.below << "</td><td>" << r.above << "</td></tr>\n";
    else
      h << "<td></td><td></td><td></td></tr>\n";
  }
  h << "</table>\n";
  h << "<h2>Metamodel accuracy (paper Fig. 5)</h2>\n<table><tr><th>response</th><th>points</th><th>R²</th><th>RMS</th>"
       "<th>RMS / range</th><th>LOO RMS</th><th>LOO R²</th><th>LOO max error</th><th>shape c</th></tr>\n";
  for (const auto& f : a.fits)
    h << "<tr><td>" << html(f.response) << "</td><td>" << f.accuracy.n_points << "</td><td>" << short_num(f.accuracy.r2)
      << "</td><td>" << short_num(f.accuracy.rms) << "</td><td>" << short_num(f.accuracy.rms_rel) << "</td><td>"
      << short_num(f.accuracy.loo_rms) << "</td><td>" << short_num(f.accuracy.loo_r2) << "</td><td>"
      << short_num(f.accuracy.loo_max_abs_error) << "</td><td>" << short_num(f.accuracy.shape) << "</td></tr>\n";
  h << "</table>\n";
  auto img = [&](const std::string& prefix) {
    for (const auto& m : made)
      if (m.rfind(prefix, 0) == 0) h << "<img src=\"report/" << html(m) << "\" alt=\"" << html(m) << "\">\n";
  };
  img("fe_vs_surrogate_");
  for (const auto& [r, idx] : a.sobol) {
    h << "<h2>Sobol indices of " << html(r) << " (paper Fig. 6)</h2>\n<table><tr><th>variable</th><th>S<sub>i</sub></th>"
      << "<th>CI</th><th>T<sub>i</sub></th><th>CI</th><th>share S</th><th>share T</th></tr>\n";
    for (std::size_t i = 0; i < idx.names.size(); ++i) {
      const auto k = static_cast<Eigen::Index>(i);
      h << "<tr><td>" << html(idx.names[i]) << "</td><td>" << short_num(idx.first(k)) << "</td><td>["
        << short_num(idx.first_ci(k, 0)) << ", " << short_num(idx.first_ci(k, 1)) << "]</td><td>" << short_num(idx.total(k))
        << "</td><td>[" << short_num(idx.total_ci(k, 0)) << ", " << short_num(idx.total_ci(k, 1)) << "]</td><td>"
        << short_num(100 * idx.shares_first(k)) << "%</td><td>" << short_num(100 * idx.shares_total(k)) << "%</td></tr>\n";
    }
    h << "</table>\n";
    img("sobol_" + file_part(r) + ".");
  }
  if (a.optimum) {
    h << "<h2>Optimum on the metamodel</h2>\n<table><tr>";
    for (const auto& v : vars) h << "<th>" << html(v.name) << "</th>";
    for (const auto& [r, x] : a.optimum->best_responses) h << "<th>" << html(r) << " (surrogate)</th>";
    h << "<th>F<sub>SM</sub></th></tr><tr>";
    for (const auto& v : vars) h << "<td>" << short_num(a.optimum->best.at(v.name)) << "</td>";
    for (const auto& [r, x] : a.optimum->best_responses) h << "<td>" << short_num(x) << "</td>";
    h << "<td>" << short_num(a.optimum->objective) << "</td></tr></table>\n";
    const auto& no = a.optimum->near_optimal;
    h << "<p>Near-optimal set (F &lt; " << short_num(no.tolerance) << "): " << no.count << " of " << no.samples
      << " sampled points";
    if (no.count > 0) {
      h << "; ranges:";
      for (std::size_t j = 0; j < no.names.size(); ++j)
        h << " " << html(no.names[j]) << " [" << short_num(no.ranges(static_cast<Eigen::Index>(j), 0)) << ", "
          << short_num(no.ranges(static_cast<Eigen::Index>(j), 1)) << "]";
    }
    h << ".</p>\n";
  }
  // Each infill point with its coordinates and its targets on both models: the optimum above comes
  // from the metamodel refitted with the infill points, so the verified design is the row marked
  // "yes", not necessarily that optimum.
  h << "<h2>Verification (paper Table 6)</h2>\n<table><tr><th>iteration</th><th>point</th>";
  for (const auto& v : vars) h << "<th>" << html(v.name) << "</th>";
  for (const auto& t : def.targets)
    h << "<th>" << html(t.response) << " (surrogate)</th><th>" << html(t.response) << " (backend)</th>";
  h << "<th>status</th><th>F<sub>SM</sub></th><th>F<sub>FM</sub></th><th>verified</th></tr>\n";
  auto cell = [](const NamedValues& values, const std::string& name) {
    const auto it = values.find(name);
    return it == values.end() ? std::string("–") : short_num(it->second);
  };
  for (const auto& v : a.verification) {
    h << "<tr><td>" << v.iteration << "</td><td>" << v.point_id << "</td>";
    for (const auto& x : vars) h << "<td>" << cell(v.point, x.name) << "</td>";
    for (const auto& t : def.targets)
      h << "<td>" << cell(v.predicted, t.response) << "</td><td>" << cell(v.actual, t.response) << "</td>";
    h << "<td>" << v.status << "</td><td>" << short_num(v.f_sm) << "</td><td>" << short_num(v.f_fm) << "</td><td>"
      << (v.verified ? "yes" : "no") << "</td></tr>\n";
  }
  h << "</table>\n";
  const auto verified = std::find_if(a.verification.begin(), a.verification.end(),
                                     [](const VerificationStep& v) { return v.verified; });
  if (verified != a.verification.end()) h << "<p>Verified design: point " << verified->point_id << ".</p>\n";
  if (!a.reruns.empty()) {
    h << "<h2>Sampled points closest to the optimum, rerun</h2>\n<table><tr><th>rank</th><th>point</th><th>distance</th>"
         "<th>F original</th><th>F rerun</th><th>status</th></tr>\n";
    for (const auto& r : a.reruns)
      h << "<tr><td>" << r.rank << "</td><td>" << r.source_id << "</td><td>" << short_num(r.distance) << "</td><td>"
        << short_num(r.f_original) << "</td><td>" << short_num(r.f_rerun) << "</td><td>" << r.status << "</td></tr>\n";
    h << "</table>\n";
  }
  h << "<h2>Response curves and objective maps (paper Figs. 7–9)</h2>\n";
  img("curves_");
  img("map_");
  if (std::find(made.begin(), made.end(), "steps.png") != made.end())
    h << "<h2>Load steps at the optimum (paper Figs. 15–16)</h2>\n<img src=\"report/steps.png\" alt=\"steps\">\n";
  if (n_failed > 0) {
    h << "<h2>Failed points (excluded from the fit)</h2>\n<table><tr><th>id</th><th>stage</th><th>attempts</th>"
         "<th>reason</th></tr>\n";
    for (const auto& p : points)
      if (p.status == PointStatus::failed)
        h << "<tr><td>" << p.id << "</td><td>" << p.stage << "</td><td>" << p.attempts << "</td><td style=\"text-align:left\">"
          << html(p.message) << "</td></tr>\n";
    h << "</table>\n";
  }
  h << "<p>Tables: <a href=\"report/points.csv\">points.csv</a>, <a href=\"report/accuracy.csv\">accuracy.csv</a>, "
       "<a href=\"report/verification.csv\">verification.csv</a>, <a href=\"report/near_optimal.csv\">near_optimal.csv</a>; "
       "all numbers in <a href=\"report.json\">report.json</a>.</p>\n</body></html>\n";
  write(output_dir / "report.html", h.str());
  return out;
}

ReportSummary rebuild_report(const fs::path& output_dir) {
  const Store store = Store::open_existing(output_dir);
  const auto meta = store.meta("definition");
  if (!meta) throw StoreError(store.path().string() + ": no study definition recorded");
  StudyDefinition def = definition_from_json(*meta);
  def.output = fs::absolute(output_dir);
  Analysis a = assemble(store, def);
  return write_report(def.output, def, store.points(), a);
}

}  // namespace prestretch::study
