#pragma once
// The study report in the output dir:
//   report.json          the definition, point counts and the whole Analysis (fits, Sobol, optimum,
//                        verification steps F_SM/F_FM, reruns, near-optimal set, warnings)
//   report.html          the tables and the plots
//   report/*.csv         points, failed points, accuracy, FE vs surrogate (Fig. 5), Sobol (Fig. 6),
//                        verification (Table 6), near-optimal set, 1-D curves, 2-D objective maps
//   report/*.png         gnuplot plots: FE vs surrogate with the 1:1 line, Sobol bars with CIs,
//                        1-D response curves through the optimum, 2-D objective maps over the pairs
//                        of the dominant variables (Figs. 7-9)
// gnuplot is run as a program (posix_spawnp, no shell); without it the PNGs are skipped with a
// warning in report.json, the rest is written anyway. All files are written atomically.
#include <filesystem>
#include <string>
#include <vector>

#include "study/analysis.hpp"

namespace prestretch::study {

struct ReportSummary {
  std::vector<std::filesystem::path> files;  // everything written
  std::vector<std::string> warnings;          // e.g. gnuplot missing or failing
};

ReportSummary write_report(const std::filesystem::path& output_dir, const StudyDefinition& def,
                           const std::vector<PointRecord>& points, Analysis& analysis);

// `prestretch study report DIR`: the analysis rebuilt from the database, the report rewritten.
ReportSummary rebuild_report(const std::filesystem::path& output_dir);

}  // namespace prestretch::study
