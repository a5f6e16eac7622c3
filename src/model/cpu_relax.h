#pragma once
/// @file cpu_relax.h
/// The pause of a polling loop (the worker pool, the spin pair): tells the core that this thread
/// spins, so that its sibling hyper-thread and the memory system are not flooded. Private to
/// fcmnet_model (src/model, not installed).

namespace fcmnet {

inline void cpuRelax() {
#if defined(__x86_64__) || defined(__i386__)
  __builtin_ia32_pause();
#elif defined(__aarch64__)
  asm volatile("yield");
#endif
}

}  // namespace fcmnet
