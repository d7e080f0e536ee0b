// mic-pin's native modules' shared pieces (header-only; included by controllers/cpp/arm_batch.cpp and
// mic_pin/sim/cpp/plant_step.cpp, whose builds put this folder on the include path: mic_pin/native_build.py).
#pragma once

#include <pinocchio/multibody.hpp>
#include <pinocchio/serialization.hpp>

#include <memory>
#include <string>
#include <unordered_map>

namespace mic_pin_native
{
  /// The model of a Pinocchio text archive, parsed once per archive (a small cache: set-up cost, not per tick).
  inline const pinocchio::Model & parsed_model(const std::string & archive)
  {
    static std::unordered_map<std::string, std::unique_ptr<pinocchio::Model>> cache;
    const auto it = cache.find(archive);
    if (it != cache.end())
      return *it->second;
    if (cache.size() >= 16)
      cache.clear();
    auto m = std::make_unique<pinocchio::Model>();
    m->loadFromString(archive);
    return *(cache[archive] = std::move(m));
  }
} // namespace mic_pin_native
