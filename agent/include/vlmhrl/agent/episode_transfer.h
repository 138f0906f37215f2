// An episode's training data as bytes: the processes of a data-parallel run exchange their
// episodes so that any process can take any episode of a minibatch (HrlPpo::update_shared).
// Only what an update reads travels: the history's tokens, media locations, decision positions
// and image count, the images, and per subgoal the action, log-probability, value, advantage and
// return. Native byte order: every process of a run runs on the same kind of machine.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

#include "vlmhrl/agent/rollout.h"

namespace vlmhrl::agent {

// Appends the update fields of `ep` (with advantages computed) to `out`.
void append_update_fields(const HrlEpisode& ep, std::vector<uint8_t>& out);

// Reads one episode written by append_update_fields, starting at `at`, which it advances. The
// other fields stay empty (subgoals holds the actions, history.media default entries). Throws
// std::runtime_error on truncated or inconsistent bytes.
HrlEpisode read_update_fields(std::span<const uint8_t> bytes, size_t& at);

}  // namespace vlmhrl::agent
