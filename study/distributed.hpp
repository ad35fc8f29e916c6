#pragma once
// Spreading a study's evaluations over MPI ranks (`mpirun -n N prestretch study run FILE`).
// Rank 0 owns the database and runs everything else (design, analysis, report) exactly as a
// serial run; it hands one point at a time to ranks 1..N-1, which evaluate it with their own
// backend and send the Evaluation back. Results are therefore identical to a serial run: each
// point is evaluated independently and committed by rank 0 as it arrives.
//
// MPI is initialised only when the process was started by an MPI launcher with more than one
// rank (OMPI_COMM_WORLD_SIZE / PMI_SIZE / PMIX_SIZE in the environment); otherwise, and when the
// library was built without MPI, a study runs locally with threads.
#include <memory>
#include <nlohmann/json.hpp>
#include <string>

#include "fe_backend/backend.hpp"

namespace prestretch::study {

class Cluster {
 public:
  // Initialises MPI when launched with more than one rank; a local "cluster" of one otherwise.
  static std::unique_ptr<Cluster> join();
  ~Cluster();  // rank 0: tells the workers to stop; everyone: MPI_Finalize
  Cluster(const Cluster&) = delete;
  Cluster& operator=(const Cluster&) = delete;

  int rank() const { return rank_; }
  int size() const { return size_; }
  bool distributed() const { return size_ > 1; }

  // Rank 0: send a point to a worker rank / wait for any worker's result.
  void send_point(int worker, std::int64_t id, const fe_backend::NamedValues& values);
  struct Result {
    int worker = 0;
    std::int64_t id = 0;
    fe_backend::Evaluation evaluation;
    std::string host;
  };
  Result receive_result();
  void stop_workers();

  // Ranks > 0: evaluate points until rank 0 says stop. make_backend may throw: every point then
  // fails with that message (rank 0 records it) instead of the run hanging.
  void serve(const std::function<std::unique_ptr<fe_backend::Backend>()>& make_backend);

 private:
  Cluster() = default;
  int rank_ = 0, size_ = 1;
  bool initialized_ = false, stopped_ = false;
};

}  // namespace prestretch::study
