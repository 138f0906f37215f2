// The text-and-image view of an episode history that the high-level policy reads.
//
// A history is built segment by segment: the prefix (goal and first observation), then per
// finished subgoal its text, its image group and its status. Each segment is tokenised on
// its own and the ids appended, so appending a subgoal never changes earlier tokens: the
// model may keep its state for the prefix and process only the new tokens.
//
// Author style (default):  [prior knowledge: ]Mission:
// <goal>|image|[start]<sg1>!|image..|[Success]... Paper style:
// <goal>|image|[Start]<sg1>|image..|[Success]...
#pragma once

#include <cstdint>
#include <string>
#include <string_view>
#include <vector>

namespace vlmhrl::model {
class BpeTokenizer;
}

namespace vlmhrl::agent {

inline constexpr int kObservationBytes = 147;  // BabyAI 7x7x3 symbolic view

enum class HistoryMode { kFull, kAbstract };
enum class HistoryStyle { kAuthor, kPaper };
enum class SubgoalOutcome { kInProgress, kSuccess, kFailure };

// "[Success]", "[Failure]", "[InProgress]".
std::string_view outcome_text(SubgoalOutcome outcome);

// Which observation of the episode an image of the history is.
struct MediaRef {
  int subgoal = -1;  // -1: the observation after reset; otherwise the subgoal's index
  int step = 0;      // index into that subgoal's post-action observations
  bool operator==(const MediaRef&) const = default;
};

// Token ids, where each image is attached, and where decisions are read.
struct TokenizedHistory {
  std::vector<int32_t> ids;
  // One entry per token: 1 where an image is attached (its media location), else 0.
  std::vector<uint8_t> media_locations;
  // The images in attachment order; media_locations has exactly media.size() ones.
  std::vector<MediaRef> media;
  // Token index of the decision for subgoal k: the last token of the prefix for k = 0,
  // then the last token of subgoal k-1's status.
  std::vector<int32_t> decision_positions;
};

// Builds a TokenizedHistory incrementally. The tokenizer must outlive the builder.
class HistoryBuilder {
 public:
  HistoryBuilder(const model::BpeTokenizer& tokenizer, HistoryMode mode,
                 HistoryStyle style = HistoryStyle::kAuthor);

  // Clears the history and appends the prefix with the goal and the initial observation.
  void start(std::string_view goal);

  // Appends a finished subgoal that took `steps` primitive steps (>= 1), each with one
  // post-action observation. A full history attaches all of them, an abstract one the
  // first and the last (the same one twice after a one-step subgoal).
  void add_subgoal(std::string_view text, int steps, SubgoalOutcome outcome);

  const TokenizedHistory& history() const { return history_; }
  int num_subgoals() const { return num_subgoals_; }
  HistoryMode mode() const { return mode_; }
  HistoryStyle style() const { return style_; }

  // Ids the segments use, exposed for tests and for models that special-case them.
  static constexpr int32_t kBarId = 91;      // "|"
  static constexpr int32_t kImageId = 9060;  // "image"

 private:
  void append_text(std::string_view text);
  // Appends "|" "image"*n "|" and the media locations of its n images.
  void append_image_group(int subgoal, const std::vector<int>& steps);
  void push_decision();

  const model::BpeTokenizer& tokenizer_;
  HistoryMode mode_;
  HistoryStyle style_;
  TokenizedHistory history_;
  int num_subgoals_ = 0;
  bool started_ = false;
};

// The inclusive running count of images per token (tau in the cross-attention mask):
// token t has seen tau[t] images; text before the first image has tau 0.
std::vector<int32_t> media_time(const std::vector<uint8_t>& media_locations);

}  // namespace vlmhrl::agent
