#pragma once
// Transfer of a displacement field from one mesh of a set of bodies to another mesh of the same
// bodies (mesh sequencing: an equilibrium found on a coarse mesh as the start of Newton on a finer
// one, PETSc's "grid sequencing").
#include <Eigen/Dense>
#include <functional>
#include <string>

#include "fe_backend/fe/mesh.hpp"

namespace prestretch::fe {

// Which body a region belongs to (e.g. one muscle with its tendons); −1: none.
using BodyOfRegion = std::function<int(const std::string& region_name)>;

// Each node of `to` that belongs to a body (through the regions of its tets) takes the linear
// interpolation of `u_from` in the tet of the same body of `from` that contains it. A node outside
// all of them, as where a finer polygonal surface bulges past a coarser one, takes the linear
// extrapolation from the tet nearest to it, so a field linear in the reference
// coordinates is transferred exactly everywhere. Nodes of no body get zero. Throws
// std::invalid_argument when `u_from` does not match `from`, or when a body of `to` has no tets in
// `from`.
Eigen::Matrix3Xd transfer_displacement(const Mesh& from, const Eigen::Matrix3Xd& u_from, const Mesh& to,
                                       const BodyOfRegion& body_of_region);

}  // namespace prestretch::fe
