// ThreadSanitizer annotations of the hand-offs gRPC makes between a
// reactor's threads. Debian's gRPC core is not instrumented, so TSan does
// not see that a reactor's callback (OnReadDone, OnWriteDone, OnDone, ...)
// runs after the operation that started it (StartRead, StartWrite, Finish),
// which gRPC's completion queue orders. Each start of an operation releases
// the reactor and each callback acquires it: what aloft wrote before the
// start happens before the callback, and nothing else is implied (a write
// after the start, read by the callback, is still a race). No code without
// -fsanitize=thread.
#pragma once

#if defined(__SANITIZE_THREAD__)
#define ALOFT_TSAN_ANNOTATIONS 1
#elif defined(__has_feature)
#if __has_feature(thread_sanitizer)
#define ALOFT_TSAN_ANNOTATIONS 1
#endif
#endif

#ifdef ALOFT_TSAN_ANNOTATIONS
extern "C" void __tsan_acquire(void* addr);
extern "C" void __tsan_release(void* addr);
#endif

namespace aloft::server::rpc {

// Before a reactor starts a gRPC operation.
inline void HandOff([[maybe_unused]] void* reactor) {
#ifdef ALOFT_TSAN_ANNOTATIONS
  __tsan_release(reactor);
#endif
}

// First thing in a reactor's callback.
inline void TakeOver([[maybe_unused]] void* reactor) {
#ifdef ALOFT_TSAN_ANNOTATIONS
  __tsan_acquire(reactor);
#endif
}

}  // namespace aloft::server::rpc
