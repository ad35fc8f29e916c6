#include "fe_backend/fe/forces.hpp"

#include <stdexcept>

namespace prestretch::fe {

std::map<std::string, NodeSetForce> node_set_forces(const Assembler& assembler, const State& state,
                                                    const std::vector<std::string>& sets) {
  const Mesh& mesh = assembler.problem().mesh;
  if (!state.initialized || state.displacement.cols() != mesh.num_nodes())
    throw std::invalid_argument("node_set_forces: the state does not belong to this mesh");
  Eigen::VectorXd z = assembler.unknowns(state.displacement, state.hinge_angle);
  LoadValues loads = state.loads;
  loads.hinge_angle = state.hinge_angle;
  loads.hinge_moment = state.hinge_moment;
  Eigen::VectorXd R;
  ResidualDetails details;
  if (!assembler.residual(z, loads, R, &details))
    throw std::invalid_argument("node_set_forces: the configuration has an inverted element");
  std::map<std::string, NodeSetForce> out;
  for (const std::string& name : sets) {
    NodeSetForce f;
    for (int a : mesh.node_set(name)) f.force -= details.nodal_residual.col(a);
    f.magnitude = f.force.norm();
    out[name] = f;
  }
  return out;
}

}  // namespace prestretch::fe
