#include "cage/embeddings/features.h"

namespace cage::embeddings {

StatusOr<ExampleSet> ExtractExamples(const kg::TripleStore& store, const FeatureOptions& options) {
  return InternalError("ExtractExamples: not implemented yet");
}

StatusOr<ExampleSet> ExamplesFromRequest(const kg::TripleStore& store, const RankRequest& request,
                                         const FeatureOptions& options) {
  return InternalError("ExamplesFromRequest: not implemented yet");
}

std::string VocabularyName(std::string_view term) { return std::string(term); }

}  // namespace cage::embeddings
