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
//                              :fibre-frame=unstretched takes the fibre law in that frame
//   arm[:OPTIONS]              the embedded FE elbow, e.g. arm:coarse (fe_backend/arm/arm_backend.hpp)
//   model:FILE.json            a fitted surrogate
//   batch:'CMD {in} {out}'     a program run once over a CSV of points
// Throws std::invalid_argument naming the spec for anything unknown or malformed.
std::unique_ptr<Backend> make_backend(std::string_view spec);

}  // namespace prestretch::fe_backend
