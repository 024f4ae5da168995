#pragma once
/// @file
/// Output files that appear whole or not at all: written under a temporary name in the target's
/// directory and renamed over the target on commit(). An AtomicFile destroyed without commit()
/// (an exception, a failed run) removes its temporary and leaves any previous file untouched.
/// A failed write (a full disk, a file-size limit) is reported with the system's reason, kept
/// from the first write that failed (io::OutputFile).

#include <meld/core/error.hpp>

#include <fcntl.h>
#include <unistd.h>

#include <array>
#include <cerrno>
#include <cstring>
#include <filesystem>
#include <ostream>
#include <streambuf>
#include <string>
#include <system_error>

namespace meld::io {

namespace detail {

/// The stream buffer of io::OutputFile: a POSIX file descriptor and the errno of its first failed
/// write (after which nothing more is written).
class FdBuffer : public std::streambuf {
 public:
  FdBuffer() { setp(buffer_.data(), buffer_.data() + buffer_.size()); }
  FdBuffer(const FdBuffer&) = delete;
  FdBuffer& operator=(const FdBuffer&) = delete;
  ~FdBuffer() override {
    if (fd_ >= 0) ::close(fd_);
  }
  /// open(2) for writing; false with errno set on failure.
  bool open(const std::filesystem::path& path) {
    fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0666);
    return fd_ >= 0;
  }
  /// Write what is buffered and close(2); the errno of the first failure, 0 if none.
  int close() {
    if (fd_ >= 0) {
      drain();
      if (::close(fd_) != 0 && error_ == 0) error_ = errno;
      fd_ = -1;
    }
    return error_;
  }
  int error() const { return error_; }

 protected:
  int_type overflow(int_type c) override {
    if (!drain()) return traits_type::eof();
    if (!traits_type::eq_int_type(c, traits_type::eof())) {
      *pptr() = traits_type::to_char_type(c);
      pbump(1);
    }
    return traits_type::not_eof(c);
  }
  int sync() override { return drain() ? 0 : -1; }

 private:
  bool drain() {
    const char* p = pbase();
    auto todo = static_cast<std::size_t>(pptr() - pbase());
    setp(buffer_.data(), buffer_.data() + buffer_.size());
    if (error_ != 0 || fd_ < 0) return error_ == 0 && todo == 0;
    while (todo > 0) {
      const ::ssize_t n = ::write(fd_, p, todo);
      if (n < 0) {
        if (errno == EINTR) continue;
        error_ = errno;
        return false;
      }
      p += n;
      todo -= static_cast<std::size_t>(n);
    }
    return true;
  }

  int fd_ = -1;
  int error_ = 0;
  std::array<char, 1 << 16> buffer_{};
};

// Base-from-member: the buffer exists before the std::ostream that writes to it.
struct FdBufferHolder {
  FdBuffer buffer;
};

}  // namespace detail

/// A file written through a std::ostream that remembers why its first failed write failed
/// (`errno` of write(2) or close(2)), which std::ofstream forgets. Opening raises meld::Error with
/// the reason; close() raises meld::Error "writing '<path>' failed: <reason>" if any write failed.
class OutputFile : private detail::FdBufferHolder, public std::ostream {
 public:
  explicit OutputFile(std::filesystem::path path) : std::ostream(&buffer), path_(std::move(path)) {
    if (!buffer.open(path_)) raise("cannot open '", path_.string(), "' for writing: ", std::strerror(errno));
  }
  OutputFile(const OutputFile&) = delete;
  OutputFile& operator=(const OutputFile&) = delete;

  /// Write what is buffered and close; raises meld::Error with the reason if a write failed.
  void close() {
    if (const int err = buffer.close(); err != 0) {
      setstate(std::ios::badbit);
      raise("writing '", path_.string(), "' failed: ", std::strerror(err));
    }
  }
  /// errno of the first failed write, 0 while none failed.
  int error() const { return buffer.error(); }
  const std::filesystem::path& path() const { return path_; }

 private:
  std::filesystem::path path_;
};

class AtomicFile {
 public:
  explicit AtomicFile(std::filesystem::path target) : target_(std::move(target)), out_(make_tmp(target_)) {
    out_.precision(16);
  }
  AtomicFile(const AtomicFile&) = delete;
  AtomicFile& operator=(const AtomicFile&) = delete;
  ~AtomicFile() {
    if (!committed_) {
      try {
        out_.close();
      } catch (const Error&) {
      }
      std::error_code ec;
      std::filesystem::remove(tmp_name(target_), ec);
    }
  }

  std::ostream& stream() { return out_; }
  template <class T>
  AtomicFile& operator<<(const T& v) {
    out_ << v;
    return *this;
  }

  /// Flush, close and rename over the target. Raises meld::Error with the system's reason if any
  /// write failed (the target is then untouched).
  void commit() {
    out_.close();
    const auto tmp = tmp_name(target_);
    std::error_code ec;
    std::filesystem::rename(tmp, target_, ec);
    if (ec) raise("cannot rename '", tmp.string(), "' to '", target_.string(), "': ", ec.message());
    committed_ = true;
  }
  const std::filesystem::path& path() const { return target_; }

 private:
  static std::filesystem::path tmp_name(const std::filesystem::path& target) {
    auto tmp = target;
    tmp += ".tmp";
    return tmp;
  }
  // The directory first, then the temporary's path.
  static std::filesystem::path make_tmp(const std::filesystem::path& target) {
    const auto dir = target.parent_path();
    std::error_code ec;
    if (!dir.empty()) std::filesystem::create_directories(dir, ec);
    if (ec) raise("cannot create directory '", dir.string(), "': ", ec.message());
    return tmp_name(target);
  }

  std::filesystem::path target_;
  OutputFile out_;
  bool committed_ = false;
};

}  // namespace meld::io
