#pragma once
// An allocator for grids of many megabytes (the renderer's supersample grids, the speckle
// fields): 2 MiB-aligned blocks that the kernel is asked to back with huge pages (Linux
// transparent huge pages in "madvise" mode), so that the first touch of a 100 MB grid costs
// about 50 page faults instead of 26 000. Where the advice is not taken the pages are ordinary.
// Freed blocks are kept for reuse, up to 1 GiB in all: a process that renders stack after stack
// (a study, a dataset, the benchmark) asks for the same sizes again, and a fresh block costs a
// fault and the kernel's zeroing of every 2 MiB page on first touch. When a new size does not
// fit, the oldest kept blocks go first. The allocator does not clear a block it hands out again:
// its users must fill what they read (assign(n, value) does; resize() leaves the members of a
// type such as Eigen::Vector3f uninitialised).

#include <sys/mman.h>

#include <cstddef>
#include <mutex>
#include <new>
#include <utility>
#include <vector>

namespace sltwin {

namespace detail {
class HugeBlockPool {
 public:
  static constexpr std::size_t kMaxHeld = std::size_t(1) << 30;
  // A kept block of exactly this size, or nullptr.
  void* take(std::size_t bytes) {
    const std::lock_guard<std::mutex> lock(m_);
    for (std::size_t i = free_.size(); i-- > 0;)
      if (free_[i].first == bytes) {
        void* p = free_[i].second;
        free_.erase(free_.begin() + std::ptrdiff_t(i));
        held_ -= bytes;
        return p;
      }
    return nullptr;
  }
  // Keeps the block, freeing the oldest kept ones while more than kMaxHeld would be held; false
  // (the caller frees it): a block larger than kMaxHeld, or no memory for the list.
  bool keep(void* p, std::size_t bytes, void (*release)(void*)) {
    if (bytes == 0 || bytes > kMaxHeld) return false;
    const std::lock_guard<std::mutex> lock(m_);
    try {
      free_.reserve(free_.size() + 1);
    } catch (const std::bad_alloc&) {
      return false;
    }
    std::size_t drop = 0;
    while (held_ + bytes > kMaxHeld) {
      release(free_[drop].second);
      held_ -= free_[drop].first;
      ++drop;
    }
    free_.erase(free_.begin(), free_.begin() + std::ptrdiff_t(drop));
    free_.emplace_back(bytes, p);
    held_ += bytes;
    return true;
  }

 private:
  std::mutex m_;
  std::vector<std::pair<std::size_t, void*>> free_;
  std::size_t held_ = 0;
};
// Never destroyed: worker threads may free their grids after static destructors have run; the
// blocks still held at exit go back to the system with the process.
inline HugeBlockPool& huge_block_pool() {
  static HugeBlockPool* pool = new HugeBlockPool;
  return *pool;
}
}  // namespace detail

template <class T>
struct HugePageAllocator {
  using value_type = T;
  HugePageAllocator() = default;
  template <class U>
  HugePageAllocator(const HugePageAllocator<U>&) {}
  static constexpr std::size_t kHuge = std::size_t(2) << 20;
  T* allocate(std::size_t n) {
    if (n > (std::size_t(-1) - kHuge) / sizeof(T)) throw std::bad_array_new_length();
    const std::size_t bytes = block_bytes(n);
    if (void* kept = detail::huge_block_pool().take(bytes)) return static_cast<T*>(kept);
    void* p = ::operator new(bytes, std::align_val_t(kHuge));
#ifdef MADV_HUGEPAGE
    madvise(p, bytes, MADV_HUGEPAGE);
#endif
    return static_cast<T*>(p);
  }
  void deallocate(T* p, std::size_t n) {
    if (!detail::huge_block_pool().keep(p, block_bytes(n), &release)) release(p);
  }
  static void release(void* p) { ::operator delete(p, std::align_val_t(kHuge)); }
  static std::size_t block_bytes(std::size_t n) { return (n * sizeof(T) + kHuge - 1) / kHuge * kHuge; }
  template <class U>
  bool operator==(const HugePageAllocator<U>&) const {
    return true;
  }
};

}  // namespace sltwin
