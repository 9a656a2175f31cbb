// sanitizer.h: HEXREFINE_SANITIZER_ALLOCATOR is 1 in a build whose sanitizer replaces
// malloc (address, thread, memory), where allocator tuning must stand aside so the
// sanitizer sees every block.
#pragma once

#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
#define HEXREFINE_SANITIZER_ALLOCATOR 1
#elif defined(__has_feature)
#if __has_feature(address_sanitizer) || __has_feature(thread_sanitizer) || __has_feature(memory_sanitizer)
#define HEXREFINE_SANITIZER_ALLOCATOR 1
#endif
#endif
#ifndef HEXREFINE_SANITIZER_ALLOCATOR
#define HEXREFINE_SANITIZER_ALLOCATOR 0
#endif
