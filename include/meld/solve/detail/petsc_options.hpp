#pragma once
/// @file
/// detail::PetscScopedOptions: options of one list in PETSc's global database for a scope, the
/// values they replace restored at its end (meld::Petsc's Params::options, the plain solver options
/// copied under its prefix, the method's defaults; docs/design.md#petsc). Where MELD_HAVE_PETSC is
/// defined.

#if defined(MELD_HAVE_PETSC)

#include <petscsys.h>

#include <cctype>
#include <cstddef>
#include <string>
#include <utility>
#include <vector>

namespace meld::detail {

/// The options of one list, under a prefix, in the global database for a scope; the values they
/// replace are restored (or cleared) at its end. With `keep_set`, an option already given under
/// the prefix is left alone: a default, not an override. With `copies`, the list is of plain
/// options copied under the prefix, and a plain option whose copy was read is marked as used
/// (for -options_left).
class PetscScopedOptions {
 public:
  PetscScopedOptions(const std::string& text, const std::string& prefix, bool keep_set, bool copies = false) {
    std::string kept;
    const auto words = split(text);
    for (std::size_t i = 0; i < words.size(); ++i) {
      if (!is_option(words[i])) continue;
      const bool has_value = i + 1 < words.size() && !is_option(words[i + 1]);
      const std::string full = "-" + prefix + words[i].substr(1);
      if (keep_set && is_set(full)) continue;
      saved_.push_back(save(full));
      if (copies) saved_.back().source = words[i];
      kept += " " + words[i] + (has_value ? " " + words[i + 1] : "");
    }
    if (kept.empty()) return;
    if (!prefix.empty()) PetscOptionsPrefixPush(nullptr, prefix.c_str());
    code_ = PetscOptionsInsertString(nullptr, kept.c_str());
    if (!prefix.empty()) PetscOptionsPrefixPop(nullptr);
  }
  ~PetscScopedOptions() {
    for (const auto& s : saved_) {
      // PetscOptionsUsed takes the name without its dash.
      PetscBool used = PETSC_FALSE;
      if (!s.source.empty() && PetscOptionsUsed(nullptr, s.name.c_str() + 1, &used) == 0 && used)
        is_set(s.source);
      if (s.set)
        PetscOptionsSetValue(nullptr, s.name.c_str(), s.value.empty() ? nullptr : s.value.c_str());
      else
        PetscOptionsClearValue(nullptr, s.name.c_str());
    }
  }
  PetscScopedOptions(const PetscScopedOptions&) = delete;
  PetscScopedOptions& operator=(const PetscScopedOptions&) = delete;
  PetscErrorCode code() const { return code_; }

  /// The plain options of the database that a solver reads (-ksp_*, -pc_*, -mg_*, -mat_mumps_*),
  /// as one string; "" when `prefix` is empty (they are the solver's own then).
  static std::string plain_solver_options(const std::string& prefix) {
    if (prefix.empty()) return "";
    char* all = nullptr;
    if (PetscOptionsGetAll(nullptr, &all) != 0 || !all) return "";
    const auto words = split(all);
    PetscFree(all);
    std::string out;
    bool take = false;  // the current option is taken (and so its value)
    for (const auto& w : words) {
      if (is_option(w)) {
        take = false;
        for (const char* family : {"-ksp_", "-pc_", "-mg_", "-mat_mumps_"})
          take = take || w.rfind(family, 0) == 0;
      }
      if (take) out += " " + w;
    }
    return out;
  }

 private:
  struct Saved {
    std::string name, value;
    bool set = false;
    std::string source;  // the plain option this one copies
  };
  static std::vector<std::string> split(const std::string& text) {
    std::vector<std::string> w;
    std::string cur;
    for (const char c : text) {
      if (std::isspace(static_cast<unsigned char>(c))) {
        if (!cur.empty()) w.push_back(std::move(cur));
        cur.clear();
      } else {
        cur += c;
      }
    }
    if (!cur.empty()) w.push_back(std::move(cur));
    return w;
  }
  // "-name" (a letter after the dash): an option; "-1e-3": a value.
  static bool is_option(const std::string& w) {
    return w.size() > 1 && w[0] == '-' && std::isalpha(static_cast<unsigned char>(w[1]));
  }
  static bool is_set(const std::string& name) {
    PetscBool set = PETSC_FALSE;
    PetscOptionsHasName(nullptr, nullptr, name.c_str(), &set);
    return set;
  }
  static Saved save(const std::string& name) {
    Saved s{name, {}, false, {}};
    char buf[PETSC_MAX_PATH_LEN] = {};
    PetscBool set = PETSC_FALSE;
    PetscOptionsGetString(nullptr, nullptr, name.c_str(), buf, sizeof buf, &set);
    s.set = set;
    s.value = buf;
    return s;
  }
  std::vector<Saved> saved_;
  PetscErrorCode code_ = 0;
};

}  // namespace meld::detail

#endif  // MELD_HAVE_PETSC
