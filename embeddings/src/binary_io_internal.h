// Little-endian binary writer and bounds-checked reader of the model file (model_file.cc) and the
// blocks embedded in it (class_agnostic.cc). The reader never reads past its input: every call
// returns false instead, and the caller reports kDataLoss.
#pragma once

#include <algorithm>
#include <cstdint>
#include <cstring>
#include <string>
#include <string_view>
#include <vector>

namespace cage::embeddings::internal {

class BinaryWriter {
 public:
  template <typename T>
  void Pod(const T& v) {
    out_.append(reinterpret_cast<const char*>(&v), sizeof(T));
  }
  void Str(std::string_view s) {
    Pod<uint32_t>(static_cast<uint32_t>(s.size()));
    out_ += s;
  }
  // A count, then the values.
  template <typename T>
  void Array(const T* p, size_t n) {
    Pod<uint64_t>(n);
    out_.append(reinterpret_cast<const char*>(p), n * sizeof(T));
  }
  void Floats(const float* p, size_t n) { Array(p, n); }
  std::string& str() { return out_; }

 private:
  std::string out_;
};

class BinaryReader {
 public:
  explicit BinaryReader(std::string_view in) : in_(in) {}
  template <typename T>
  bool Pod(T* v) {
    if (in_.size() - pos_ < sizeof(T)) return false;
    std::memcpy(v, in_.data() + pos_, sizeof(T));
    pos_ += sizeof(T);
    return true;
  }
  bool Str(std::string* s) {
    uint32_t n;
    if (!Pod(&n) || in_.size() - pos_ < n) return false;
    s->assign(in_.data() + pos_, n);
    pos_ += n;
    return true;
  }
  template <typename T>
  bool Array(std::vector<T>* v) {
    uint64_t n;
    if (!Pod(&n) || (in_.size() - pos_) / sizeof(T) < n) return false;
    v->resize(n);
    if (n > 0) std::memcpy(v->data(), in_.data() + pos_, n * sizeof(T));  // data() may be null when empty
    pos_ += n * sizeof(T);
    return true;
  }
  bool Floats(std::vector<float>* v) { return Array(v); }
  // The bytes not read yet.
  std::string_view rest() const { return in_.substr(pos_); }
  void Skip(size_t n) { pos_ += std::min(n, in_.size() - pos_); }
  bool done() const { return pos_ == in_.size(); }

 private:
  std::string_view in_;
  size_t pos_ = 0;
};

}  // namespace cage::embeddings::internal
