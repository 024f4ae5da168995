#pragma once
/// @file
/// Memory advice for the large arrays meld fills once (EFG tables, sparse matrices): on Linux,
/// transparent huge pages for a range that has not been touched yet, so that a 100 MB table is
/// faulted in about 50 times instead of 25,000 (each fault of a 4 KB page costs microseconds on a
/// virtual machine). Nothing happens on other systems, for small ranges, or when the kernel's
/// THP mode is "never".

#include <cstddef>
#include <cstdint>

#if defined(__linux__)
#include <sys/mman.h>
#endif

namespace meld::detail {

/// Ranges below this are left alone (a huge page is 2 MB on x86_64 and aarch64 with 4 KB pages).
inline constexpr std::size_t huge_page_advice_min = std::size_t{8} << 20;

/// Advise the kernel to back the whole pages inside `[p, p + bytes)` with huge pages. Best effort:
/// errors are ignored, the contents are unaffected.
inline void advise_huge_pages(void* p, std::size_t bytes) noexcept {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  if (p == nullptr || bytes < huge_page_advice_min) return;
  constexpr std::uintptr_t page = 4096;  // the smallest page size; madvise needs an aligned start
  const auto begin = (reinterpret_cast<std::uintptr_t>(p) + page - 1) & ~(page - 1);
  const auto end = (reinterpret_cast<std::uintptr_t>(p) + bytes) & ~(page - 1);
  if (end > begin) (void)::madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#else
  (void)p;
  (void)bytes;
#endif
}

}  // namespace meld::detail
