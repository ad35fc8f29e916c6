#include "study/distributed.hpp"

#include <cstdlib>
#include <functional>
#include <stdexcept>

#include "study/store.hpp"

#ifdef PRESTRETCH_HAVE_MPI
#include <mpi.h>
#endif

namespace prestretch::study {
using fe_backend::Evaluation;
using fe_backend::NamedValues;

namespace {

int launched_size() {
  for (const char* name : {"OMPI_COMM_WORLD_SIZE", "PMIX_SIZE", "PMI_SIZE"})
    if (const char* v = std::getenv(name)) return std::atoi(v);
  return 1;
}

#ifdef PRESTRETCH_HAVE_MPI
constexpr int kPoint = 1, kStop = 2, kResult = 3;

void send_text(const std::string& text, int dest, int tag) {
  MPI_Send(text.data(), static_cast<int>(text.size()), MPI_CHAR, dest, tag, MPI_COMM_WORLD);
}

std::string receive_text(int source, int tag, MPI_Status* status_out) {
  MPI_Status status;
  MPI_Probe(source, tag, MPI_COMM_WORLD, &status);
  int count = 0;
  MPI_Get_count(&status, MPI_CHAR, &count);
  std::string text(static_cast<std::size_t>(count), '\0');
  MPI_Recv(text.data(), count, MPI_CHAR, status.MPI_SOURCE, status.MPI_TAG, MPI_COMM_WORLD, &status);
  if (status_out) *status_out = status;
  return text;
}
#endif

nlohmann::json to_json(const NamedValues& v) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [k, x] : v) j[k] = x;
  return j;
}

NamedValues from_json(const nlohmann::json& j) {
  NamedValues v;
  for (const auto& [k, x] : j.items()) v[k] = x.get<double>();
  return v;
}

}  // namespace

std::unique_ptr<Cluster> Cluster::join() {
  std::unique_ptr<Cluster> c(new Cluster());
  if (launched_size() <= 1) return c;
#ifdef PRESTRETCH_HAVE_MPI
  int provided = 0;
  // Only rank 0's main thread talks MPI (the local worker threads never do).
  MPI_Init_thread(nullptr, nullptr, MPI_THREAD_FUNNELED, &provided);
  c->initialized_ = true;
  MPI_Comm_rank(MPI_COMM_WORLD, &c->rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &c->size_);
#else
  throw std::runtime_error("started by an MPI launcher, but prestretch was built without MPI (install libopenmpi-dev)");
#endif
  return c;
}

Cluster::~Cluster() {
#ifdef PRESTRETCH_HAVE_MPI
  if (initialized_) {
    if (rank_ == 0) stop_workers();
    MPI_Finalize();
  }
#endif
}

void Cluster::send_point([[maybe_unused]] int worker, [[maybe_unused]] std::int64_t id,
                         [[maybe_unused]] const NamedValues& values) {
#ifdef PRESTRETCH_HAVE_MPI
  send_text(nlohmann::json{{"id", id}, {"values", to_json(values)}}.dump(), worker, kPoint);
#else
  throw std::logic_error("Cluster::send_point without MPI");
#endif
}

Cluster::Result Cluster::receive_result() {
  Result r;
#ifdef PRESTRETCH_HAVE_MPI
  MPI_Status status;
  const auto j = nlohmann::json::parse(receive_text(MPI_ANY_SOURCE, kResult, &status));
  r.worker = status.MPI_SOURCE;
  r.id = j.at("id").get<std::int64_t>();
  r.host = j.at("host").get<std::string>();
  r.evaluation.status = j.at("ok").get<bool>() ? fe_backend::Status::ok : fe_backend::Status::failed;
  r.evaluation.responses = from_json(j.at("responses"));
  r.evaluation.message = j.at("message").get<std::string>();
  r.evaluation.diagnostics = j.at("diagnostics");
  r.evaluation.wall_seconds = j.at("wall_seconds").get<double>();
#else
  throw std::logic_error("Cluster::receive_result without MPI");
#endif
  return r;
}

void Cluster::stop_workers() {
#ifdef PRESTRETCH_HAVE_MPI
  if (!initialized_ || rank_ != 0 || stopped_) return;
  for (int w = 1; w < size_; ++w) send_text("", w, kStop);
  stopped_ = true;
#endif
}

void Cluster::serve([[maybe_unused]] const std::function<std::unique_ptr<fe_backend::Backend>()>& make_backend) {
#ifdef PRESTRETCH_HAVE_MPI
  std::unique_ptr<fe_backend::Backend> backend;
  std::string setup_error;
  try {
    backend = make_backend();
  } catch (const std::exception& e) {
    setup_error = "rank " + std::to_string(rank_) + " could not start its backend: " + e.what();
  }
  const std::string host = hostname() + "/rank" + std::to_string(rank_);
  for (;;) {
    MPI_Status status;
    MPI_Probe(0, MPI_ANY_TAG, MPI_COMM_WORLD, &status);
    const std::string text = receive_text(0, status.MPI_TAG, nullptr);
    if (status.MPI_TAG == kStop) return;
    const auto j = nlohmann::json::parse(text);
    Evaluation ev;
    if (backend) {
      try {
        ev = backend->evaluate(from_json(j.at("values")));
      } catch (const std::exception& e) {
        ev.status = fe_backend::Status::failed;
        ev.message = std::string("backend threw: ") + e.what();
      }
    } else {
      ev.status = fe_backend::Status::failed;
      ev.message = setup_error;
    }
    const nlohmann::json reply{{"id", j.at("id")},
                               {"ok", ev.status == fe_backend::Status::ok},
                               {"responses", to_json(ev.responses)},
                               {"message", ev.message},
                               {"diagnostics", ev.diagnostics},
                               {"wall_seconds", ev.wall_seconds},
                               {"host", host}};
    send_text(reply.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace), 0, kResult);
  }
#else
  throw std::logic_error("Cluster::serve without MPI");
#endif
}

}  // namespace prestretch::study
