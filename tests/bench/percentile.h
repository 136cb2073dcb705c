// The benchmarks' p50/p90 counters use aloft's nearest-rank percentile.
#pragma once

#include "planners/common/percentile.h"

namespace aloft::bench {
using aloft::Percentile;
}  // namespace aloft::bench
