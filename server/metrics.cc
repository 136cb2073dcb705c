#include "server/metrics.h"

#include <cstring>
#include <map>
#include <mutex>
#include <utility>
#include <vector>

#include <prometheus/counter.h>
#include <prometheus/exposer.h>
#include <prometheus/family.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>

#include "absl/strings/str_format.h"

namespace aloft::server {

namespace {

constexpr const char* kService = "aloft.v1.Planner";

prometheus::MetricFamily Family(const char* name, const char* help, prometheus::MetricType type) {
  prometheus::MetricFamily f;
  f.name = name;
  f.help = help;
  f.type = type;
  return f;
}

void AddValue(prometheus::MetricFamily* f, double value, std::vector<prometheus::ClientMetric::Label> labels = {}) {
  prometheus::ClientMetric m;
  m.label = std::move(labels);
  if (f->type == prometheus::MetricType::Counter) {
    m.counter.value = value;
  } else {
    m.gauge.value = value;
  }
  f->metric.push_back(std::move(m));
}

// The server's state, read at each scrape.
class StateCollector final : public prometheus::Collectable {
 public:
  StateCollector(const SessionManager& sessions, const WorkerPool& pool, int queue_capacity)
      : sessions_(sessions), pool_(pool), queue_capacity_(queue_capacity) {}

  std::vector<prometheus::MetricFamily> Collect() const override {
    using prometheus::MetricType;
    std::vector<prometheus::MetricFamily> out;
    const auto sessions = sessions_.List();
    double points = 0.0;
    LayerMemory memory;
    for (const auto& s : sessions) {
      points += static_cast<double>(s->point_count());
      const LayerMemory m = s->layer_memory();
      memory.raw_points += m.raw_points;
      memory.point_cloud += m.point_cloud;
      memory.occupancy += m.occupancy;
      memory.esdf += m.esdf;
    }
    out.push_back(Family("aloft_sessions", "Sessions alive.", MetricType::Gauge));
    AddValue(&out.back(), static_cast<double>(sessions.size()));
    out.push_back(Family("aloft_session_points", "Raw points held, all sessions.", MetricType::Gauge));
    AddValue(&out.back(), points);
    out.push_back(Family("aloft_map_memory_bytes", "Memory of the map layers, all sessions, as of each session's last task.",
                         MetricType::Gauge));
    for (const auto& [layer, bytes] : std::vector<std::pair<const char*, std::uint64_t>>{
             {"raw_points", memory.raw_points}, {"point_cloud", memory.point_cloud},
             {"occupancy", memory.occupancy}, {"esdf", memory.esdf}}) {
      AddValue(&out.back(), static_cast<double>(bytes), {{"layer", layer}});
    }
    const WorkerPool::Usage usage = pool_.usage();
    out.push_back(Family("aloft_queue_waiting_requests", "Requests waiting for a worker.", MetricType::Gauge));
    AddValue(&out.back(), static_cast<double>(usage.waiting));
    out.push_back(Family("aloft_queue_capacity", "Requests that may wait for a worker (queue_capacity).", MetricType::Gauge));
    AddValue(&out.back(), queue_capacity_);
    out.push_back(Family("aloft_worker_threads", "Worker threads.", MetricType::Gauge));
    AddValue(&out.back(), static_cast<double>(usage.threads));
    out.push_back(Family("aloft_workers_busy", "Workers running a job now.", MetricType::Gauge));
    AddValue(&out.back(), static_cast<double>(usage.busy));
    out.push_back(Family("aloft_worker_busy_seconds_total", "Seconds the workers spent running jobs.", MetricType::Counter));
    AddValue(&out.back(), usage.busy_s);
    out.push_back(Family("aloft_job_estimate_seconds",
                         "Moving average of a job's run time by kind (RPC/planner), behind the admission by deadline.",
                         MetricType::Gauge));
    for (const auto& [kind, seconds] : pool_.job_estimates()) {
      AddValue(&out.back(), seconds, {{"kind", kind.empty() ? "other" : kind}});
    }
    return out;
  }

 private:
  const SessionManager& sessions_;
  const WorkerPool& pool_;
  const double queue_capacity_;
};

}  // namespace

const char* GrpcType(const char* method) {
  if (std::strcmp(method, "UploadPointCloud") == 0 || std::strcmp(method, "Teach") == 0) return "client_stream";
  if (std::strcmp(method, "Navigate") == 0) return "bidi_stream";
  return "unary";
}

struct Metrics::Impl {
  Impl(const SessionManager& sessions, const WorkerPool& pool, int queue_capacity)
      : registry(std::make_shared<prometheus::Registry>()),
        state(std::make_shared<StateCollector>(sessions, pool, queue_capacity)),
        started(prometheus::BuildCounter()
                    .Name("grpc_server_started_total")
                    .Help("RPCs started on the server.")
                    .Register(*registry)),
        handled(prometheus::BuildCounter()
                    .Name("grpc_server_handled_total")
                    .Help("RPCs completed on the server, by the code the client saw.")
                    .Register(*registry)),
        handling(prometheus::BuildHistogram()
                     .Name("grpc_server_handling_seconds")
                     .Help("Seconds from an RPC's start to its completion on the server.")
                     .Register(*registry)),
        outcomes(prometheus::BuildCounter()
                     .Name("aloft_plan_outcomes_total")
                     .Help("Planning answers, by planner and envelope outcome.")
                     .Register(*registry)),
        stages(prometheus::BuildHistogram()
                   .Name("aloft_plan_stage_seconds")
                   .Help("Seconds of each planning stage (the envelope's timings).")
                   .Register(*registry)) {}

  prometheus::Labels Call(const char* method) const {
    return {{"grpc_service", kService}, {"grpc_method", method}, {"grpc_type", GrpcType(method)}};
  }

  // Seconds, 0.5 ms to 30 s: GetSession to a long RRT or a deadline.
  const prometheus::Histogram::BucketBoundaries buckets{0.0005, 0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1,
                                                        0.25,   0.5,   1,      2.5,   5,    10,    30};
  std::shared_ptr<prometheus::Registry> registry;
  std::shared_ptr<StateCollector> state;
  prometheus::Family<prometheus::Counter>& started;
  prometheus::Family<prometheus::Counter>& handled;
  prometheus::Family<prometheus::Histogram>& handling;
  prometheus::Family<prometheus::Counter>& outcomes;
  prometheus::Family<prometheus::Histogram>& stages;
  std::unique_ptr<prometheus::Exposer> exposer;
};

Metrics::Metrics(const SessionManager& sessions, const WorkerPool& pool, int queue_capacity)
    : impl_(std::make_unique<Impl>(sessions, pool, queue_capacity)) {}

Metrics::~Metrics() = default;

absl::Status Metrics::Serve(const std::string& address) {
  try {
    // civetweb's threads, which serve the scrape, get a fixed stack of about
    // 100 KiB (Debian's build), less the static TLS of every library linked
    // into aloftd: large TLS does not belong in aloftd (the static CUDA
    // runtime's overflowed it at the first scrape; docs/benchmarks.md).
    impl_->exposer = std::make_unique<prometheus::Exposer>(address, 1);
  } catch (const std::exception& e) {
    return absl::UnavailableError(absl::StrFormat("cannot serve metrics on '%s': %s", address, e.what()));
  }
  impl_->exposer->RegisterCollectable(impl_->registry);
  impl_->exposer->RegisterCollectable(impl_->state);
  return absl::OkStatus();
}

int Metrics::port() const {
  if (!impl_->exposer) return 0;
  const std::vector<int> ports = impl_->exposer->GetListeningPorts();
  return ports.empty() ? 0 : ports.front();
}

void Metrics::CallStarted(const char* method) { impl_->started.Add(impl_->Call(method)).Increment(); }

void Metrics::CallHandled(const char* method, absl::StatusCode code, double seconds) {
  prometheus::Labels labels = impl_->Call(method);
  impl_->handling.Add(labels, impl_->buckets).Observe(seconds);
  labels.emplace("grpc_code", absl::StatusCodeToString(code));
  impl_->handled.Add(labels).Increment();
}

void Metrics::PlanAnswered(const char* method, const std::string& planner, const v1::PlanResponseEnvelope& envelope) {
  impl_->outcomes
      .Add({{"grpc_method", method}, {"planner", planner}, {"outcome", v1::Outcome_Name(envelope.outcome())}})
      .Increment();
  for (const v1::StageTiming& t : envelope.timings()) {
    impl_->stages.Add({{"grpc_method", method}, {"planner", planner}, {"stage", t.stage()}}, impl_->buckets)
        .Observe(t.seconds());
  }
}


}  // namespace aloft::server
