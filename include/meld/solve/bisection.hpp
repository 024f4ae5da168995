#pragma once
/// @file
/// Cut-back by bisection: advance a parameter (a load factor, the removed fraction of an
/// out-of-balance force) to its target in increments that are halved after a failure and grow back
/// after the successes that follow.

namespace meld {

/// How a bisected advance ended.
struct Bisection {
  bool reached = true;  ///< the target was reached (false: the cut-backs ran out)
  /// bisections in all; when the target was not reached, the attempt that exceeded the limit counts
  int cutbacks = 0;
  /// the increment of the last attempt: on failure the one that failed, so that a message can name it
  double increment = 0.0;
};

/// Advance towards a target by `attempt(increment)` until `remaining()` is false. A failed attempt
/// halves the increment (one cut-back, one level deeper); a successful one at depth d > 0 doubles it
/// again (one level up), so after a hard stretch the increment returns to its first size. Gives up,
/// with `reached == false`, on the cut-back that takes either the total of cut-backs or the depth
/// past `max_cutbacks`.
/// @param increment    the first increment (signed: its sign is the direction)
/// @param max_cutbacks bisections allowed (in all and in depth)
/// @param remaining    `() -> bool`: true while the target has not been reached
/// @param attempt      `(double increment) -> bool`: try to go `increment` further (the caller clips
///                     it at the target), true when it succeeded and was committed; on failure the
///                     caller restores the state it started from
template <class Remaining, class Attempt>
Bisection bisect(double increment, int max_cutbacks, Remaining remaining, Attempt attempt) {
  Bisection b{.reached = true, .cutbacks = 0, .increment = increment};
  int depth = 0;
  while (remaining()) {
    if (attempt(b.increment)) {
      if (depth > 0) --depth, b.increment *= 2.0;
      continue;
    }
    if (++b.cutbacks > max_cutbacks || ++depth > max_cutbacks) {
      b.reached = false;
      return b;
    }
    b.increment *= 0.5;
  }
  return b;
}

}  // namespace meld
