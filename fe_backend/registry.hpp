#pragma once
// make_backend(spec): the one place that maps a backend spec string to an implementation.
// It lives in its own library (prestretch::backends) because it knows every backend, the elbow
// models included, while those models build on the Backend interface of prestretch::fe_backend.
#include <memory>
#include <string_view>

#include "fe_backend/backend.hpp"

namespace prestretch::fe_backend {

// Backend specs accepted on every evaluating subcommand:
//   analytic:ishigami | analytic:sobol-g:a=0,1,4.5,9,99 | analytic:friedman
//   analytic:elbow-line        the line-of-action elbow (fe_backend/arm/line_of_action.hpp);
//                              (:fibre-frame=mesh: the fibre law in the meshed frame, the default
//                              before model revision 2)
//   arm[:OPTIONS]              the embedded FE elbow, e.g. arm:coarse (fe_backend/arm/arm_backend.hpp)
//   model:FILE.json            a fitted surrogate
//   batch:'CMD {in} {out}'     a program run once over a CSV of points
// Throws std::invalid_argument naming the spec for anything unknown or malformed.
std::unique_ptr<Backend> make_backend(std::string_view spec);

// The revision of a model's defaults that a spec relies on, "" when it relies on none that ever
// changed (arm::arm_model_revision; analytic:elbow-line without fibre-frame= relies on the
// frame's default, unstretched since revision 2, mesh before). A study's fingerprint holds it, so
// a database computed under older defaults is not resumed under newer ones. Does not check the
// spec (make_backend does).
std::string model_revision(std::string_view spec);

}  // namespace prestretch::fe_backend
