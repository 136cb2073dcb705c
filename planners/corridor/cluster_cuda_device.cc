#include "planners/corridor/cluster_cuda_device.h"

#include <string>

#include "planners/corridor/cluster_cuda.h"

namespace aloft::cluster {

namespace {

class CudaChecker final : public RoundChecker {
 public:
  explicit CudaChecker(cuda::Device* device) : device_(device) {}
  ~CudaChecker() override { cuda::Close(device_); }
  CudaChecker(const CudaChecker&) = delete;
  CudaChecker& operator=(const CudaChecker&) = delete;

  absl::Status Check(const std::uint8_t* labels, const int* candidates, std::size_t m, const int* targets,
                     std::size_t n, bool early, RoundVerdicts* out) override {
    out->Reset(m);
    if (const std::string why = cuda::Check(device_, labels, candidates, m, targets, n, early, out->passed.data(),
                                            out->conflicts.data(), out->words_per_row, &out->count);
        !why.empty()) {
      return absl::InternalError("convex cluster on the GPU: " + why);
    }
    return absl::OkStatus();
  }

 private:
  cuda::Device* device_;
};

class CudaDevice final : public RoundDevice {
 public:
  std::string name() const override { return "CUDA"; }
  absl::StatusOr<std::unique_ptr<RoundChecker>> Open(const RegionView& region) const override {
    cuda::Device* device = nullptr;
    if (const std::string why = cuda::Open(region, &device); !why.empty()) {
      return absl::InternalError("convex cluster on the GPU: " + why);
    }
    return std::make_unique<CudaChecker>(device);
  }
};

}  // namespace

absl::StatusOr<std::shared_ptr<const RoundDevice>> CudaRoundDevice() {
  if (const std::string why = cuda::Probe(); !why.empty()) {
    return absl::UnavailableError("no CUDA device for the convex cluster kernel: " + why);
  }
  return std::make_shared<const CudaDevice>();
}

}  // namespace aloft::cluster
