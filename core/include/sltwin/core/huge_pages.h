#pragma once
// An allocator for grids of many megabytes (the renderer's supersample grids, the speckle
// fields): 2 MiB-aligned blocks that the kernel is asked to back with huge pages (Linux
// transparent huge pages in "madvise" mode), so that the first touch of a 100 MB grid costs
// about 50 page faults instead of 26 000. Where the advice is not taken the pages are ordinary.

#include <sys/mman.h>

#include <cstddef>
#include <new>

namespace sltwin {

template <class T>
struct HugePageAllocator {
  using value_type = T;
  HugePageAllocator() = default;
  template <class U>
  HugePageAllocator(const HugePageAllocator<U>&) {}
  static constexpr std::size_t kHuge = std::size_t(2) << 20;
  T* allocate(std::size_t n) {
    if (n > (std::size_t(-1) - kHuge) / sizeof(T)) throw std::bad_array_new_length();
    const std::size_t bytes = (n * sizeof(T) + kHuge - 1) / kHuge * kHuge;
    void* p = ::operator new(bytes, std::align_val_t(kHuge));
#ifdef MADV_HUGEPAGE
    madvise(p, bytes, MADV_HUGEPAGE);
#endif
    return static_cast<T*>(p);
  }
  void deallocate(T* p, std::size_t) { ::operator delete(p, std::align_val_t(kHuge)); }
  template <class U>
  bool operator==(const HugePageAllocator<U>&) const {
    return true;
  }
};

}  // namespace sltwin
