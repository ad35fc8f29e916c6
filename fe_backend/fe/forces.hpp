#pragma once
// Resultant forces on node sets of a solved configuration, e.g. the force a muscle transmits
// through its insertion to the bone that carries it.
#include <Eigen/Dense>
#include <map>
#include <string>
#include <vector>

#include "fe_backend/fe/assembly.hpp"
#include "fe_backend/fe/solver.hpp"

namespace prestretch::fe {

struct NodeSetForce {
  Eigen::Vector3d force = Eigen::Vector3d::Zero();   // N, exerted by the body on its support
  double magnitude = 0.0;                            // N
};

// For each set: −Σ_a (f_int − f_ext)_a over its nodes at the configuration and loads of `state`
// (contact and spring forces included). On nodes that are carried by the hinge or prescribed this
// is the force the deformable body applies to the rigid body / support; on free nodes in
// equilibrium it is ~0. Throws std::invalid_argument for an unknown set.
std::map<std::string, NodeSetForce> node_set_forces(const Assembler& assembler, const State& state,
                                                    const std::vector<std::string>& sets);

}  // namespace prestretch::fe
