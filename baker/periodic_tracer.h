// The baker's view of the periodic tiling (common/periodic_tracer.h): a
// PeriodicTracer over a prepared sample, which it keeps a pointer to.
#pragma once

#include "baker/sample.h"
#include "common/bins.h"
#include "common/periodic_tracer.h"

namespace loom::bake {

using loom::PeriodicHit;
using loom::TraceEnd;

class PeriodicScene : public PeriodicTracer {
 public:
  // The sample must outlive the scene.
  static Result<PeriodicScene> build(const Sample& sample) {
    auto tracer = PeriodicTracer::build(sample.mesh.positions, sample.mesh.indices, sample.z_min, sample.z_max);
    if (!tracer) return tracer.status();
    PeriodicScene scene;
    static_cast<PeriodicTracer&>(scene) = std::move(tracer).value();
    scene.sample_ = &sample;
    return scene;
  }
  const Sample& sample() const { return *sample_; }

 private:
  const Sample* sample_ = nullptr;
};

}  // namespace loom::bake
