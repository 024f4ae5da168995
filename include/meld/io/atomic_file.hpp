#pragma once
/// @file
/// Output files that appear whole or not at all: written under a temporary name in the target's
/// directory and renamed over the target on commit(). An AtomicFile destroyed without commit()
/// (an exception, a failed run) removes its temporary and leaves any previous file untouched.

#include <meld/core/error.hpp>

#include <filesystem>
#include <fstream>
#include <string>
#include <system_error>

namespace meld::io {

class AtomicFile {
 public:
  explicit AtomicFile(std::filesystem::path target) : target_(std::move(target)) {
    const auto dir = target_.parent_path();
    std::error_code ec;
    if (!dir.empty()) std::filesystem::create_directories(dir, ec);
    if (ec) raise("cannot create directory '", dir.string(), "': ", ec.message());
    tmp_ = target_;
    tmp_ += ".tmp";
    out_.open(tmp_, std::ios::out | std::ios::trunc);
    if (!out_) raise("cannot open '", tmp_.string(), "' for writing");
    out_.precision(16);
  }
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  ~AtomicFile() {
    if (!committed_) {
      out_.close();
      std::error_code ec;
      std::filesystem::remove(tmp_, ec);
    }
  }

  std::ofstream& stream() { return out_; }
  template <class T>
  AtomicFile& operator<<(const T& v) {
    out_ << v;
    return *this;
  }

  /// Flush, close and rename over the target. Raises meld::Error if any write failed.
  void commit() {
    out_.flush();
    if (!out_) raise("writing '", tmp_.string(), "' failed");
    out_.close();
    std::error_code ec;
    std::filesystem::rename(tmp_, target_, ec);
    if (ec) raise("cannot rename '", tmp_.string(), "' to '", target_.string(), "': ", ec.message());
    committed_ = true;
  }
  const std::filesystem::path& path() const { return target_; }

 private:
  std::filesystem::path target_, tmp_;
  std::ofstream out_;
  bool committed_ = false;
};

}  // namespace meld::io
