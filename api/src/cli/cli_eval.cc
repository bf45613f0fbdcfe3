// `cage eval`: the paper's evaluation protocols on real labels (datasets/evaluation.h).
#include <chrono>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <memory>
#include <sstream>

#include "cage/datasets/evaluation.h"
#include "cage/datasets/few_shot.h"
#include "cage/datasets/sg14000.h"
#include "cage/embeddings/features.h"
#include "cage/embeddings/model.h"
#include "cage/kg/triple_store.h"
#include "cli/commands.h"
#include "cli/progress.h"

namespace cage::cli {
namespace {

struct EvalArgs {
  std::string store, data, protocol = "all", methods, json, plot, vf_features = "all", class_training = "same-task";
  int splits = 10, jobs = 2, epochs = 0, batch_size = 0, grasp_dims = -1, min_steps = -1;
  double learning_rate = 0, dropout = -1, weight_decay = -1, oov_rate = -1, class_oov_rate = -1;
  bool no_object_descriptor = false;
  std::string object_descriptor;  // on | off; default: the preset (off)
  std::string semantics, crosses, add_crosses, part_rule = "v1", select = "nested";
  std::string train_data, test_data, train_store, test_store;
  bool no_class = false;
  std::string site_geometry;
  std::string invariant_geometry;
  std::string class_agnostic_head;
  std::string hidden;
  bool vf_standardize_one_hot = false;
  uint64_t seed = 2020;
  // --protocol few-shot (datasets/few_shot.h)
  std::string shots = "0,1,3,5", ask_criterion = "diverse", ask_choose, ask_values;
  double ask_radius = 1.0, warm_learning_rate = 3e-3;
  int warm_epochs = 3, taught_weight = 20, warm_repeats = 1, head_min_contexts = 0;
};

std::vector<std::string> SplitList(const std::string& text) {
  std::vector<std::string> out;
  std::stringstream in(text);
  for (std::string item; std::getline(in, item, ',');)
    if (!item.empty()) out.push_back(item);
  return out;
}

// A graph for evaluation: a store file opened read-only, or an SG14000-layout folder imported
// in memory (with the grasp -> part rule).
StatusOr<std::unique_ptr<kg::TripleStore>> LoadGraph(const std::string& store_path, const std::string& data_dir,
                                                     datasets::GraspPartRule rule) {
  if (!store_path.empty()) return kg::TripleStore::Open({.path = store_path, .validate = true, .read_only = true});
  auto store = kg::TripleStore::InMemory();
  auto imported = datasets::ImportSg14000(*store, {.dir = data_dir, .assign_grasp_parts = true, .grasp_part_rule = rule});
  if (!imported.ok()) return imported.status().WithContext("importing " + data_dir);
  std::cerr << "imported " << data_dir << ": " << imported->ToString() << "\n";
  return store;
}

bool WriteFile(const std::string& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out << text;
  return static_cast<bool>(out);
}

// `cage eval --protocol few-shot` (datasets/few_shot.h), on the set the other protocols use.
int RunFewShotProtocol(const EvalArgs& args, const embeddings::ModelOptions& model, const embeddings::ExampleSet& set,
                       std::chrono::steady_clock::time_point start) {
  datasets::FewShotOptions options;
  options.model = model;
  options.seed = args.seed;
  options.jobs = args.jobs;
  options.taught_weight = args.taught_weight;
  options.warm_repeats = args.warm_repeats;
  if (args.head_min_contexts > 0) options.model.head.min_class_contexts = args.head_min_contexts;
  options.warm.epochs = args.warm_epochs;
  options.warm.learning_rate = args.warm_learning_rate;
  options.ask.radius = args.ask_radius;
  options.shots.clear();
  for (const std::string& k : SplitList(args.shots)) {
    try {
      options.shots.push_back(std::stoi(k));
    } catch (const std::exception&) {
      std::cerr << "cage eval: --shots: not a list of label counts: " << args.shots << "\n";
      return kExitUsage;
    }
  }
  auto criterion = embeddings::ParseLabelCriterion(args.ask_criterion);
  if (!criterion.ok()) {
    std::cerr << "cage eval: --ask-criterion: " << criterion.status().message() << "\n";
    return kExitUsage;
  }
  options.ask.criterion = *criterion;
  for (const std::string& c : SplitList(args.ask_choose)) {
    auto parsed = embeddings::ParseLabelCriterion(c);
    if (!parsed.ok()) {
      std::cerr << "cage eval: --ask-choose: " << parsed.status().message() << "\n";
      return kExitUsage;
    }
    options.choose_from.push_back(*parsed);
  }
  if (Status s = options.Validate(); !s.ok()) {
    std::cerr << "cage eval: few-shot: " << s.message() << "\n";
    return kExitUsage;
  }
  if (!args.ask_values.empty()) {  // the diagnostic instead of the protocol
    auto values = datasets::RunLabelValues(set, options, options.choose_from);
    if (!values.ok()) {
      std::cerr << "cage eval: " << values.status().ToString() << "\n";
      return kExitError;
    }
    if (!WriteFile(args.ask_values, datasets::LabelValuesToJsonLines(set, *values))) {
      std::cerr << "cage eval: cannot write " << args.ask_values << "\n";
      return kExitError;
    }
    std::cout << "wrote " << values->size() << " label values to " << args.ask_values << "\n";
    return kExitOk;
  }
  std::unique_ptr<ProgressBar> bar;
  auto report = datasets::RunFewShot(set, options, [&](size_t done, size_t total, const std::string& note) {
    if (!bar) bar = std::make_unique<ProgressBar>("few-shot", total);
    bar->Update(done, note);
  });
  bar.reset();
  if (!report.ok()) {
    std::cerr << "cage eval: " << report.status().ToString() << "\n";
    return kExitError;
  }
  std::cout << datasets::FormatFewShotTable(*report);
  if (!args.json.empty()) {
    if (!WriteFile(args.json, datasets::FewShotToJson(*report))) {
      std::cerr << "cage eval: cannot write " << args.json << "\n";
      return kExitError;
    }
    std::cout << "wrote " << args.json << "\n";
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("wall time %.1f s (few-shot %.1f s, %d jobs)\n", wall, report->seconds, options.jobs);
  return kExitOk;
}

int RunEval(const EvalArgs& args) {
  const auto start = std::chrono::steady_clock::now();
  datasets::EvalOptions options;
  const bool few_shot = args.protocol == "few-shot";
  auto protocols = few_shot ? std::vector<datasets::Protocol>{datasets::Protocol::kClassAllTasks}
                            : datasets::ParseProtocols(args.protocol);
  if (!protocols.ok()) {
    std::cerr << "cage eval: " << protocols.status().message() << "\n";
    return kExitUsage;
  }
  options.protocols = *protocols;
  if (!args.methods.empty()) options.methods = SplitList(args.methods);
  for (const auto& m : options.methods)
    if (auto s = datasets::CheckMethodName(m); !s.ok()) {
      std::cerr << "cage eval: " << s.message() << "\n";
      return kExitUsage;
    }
  options.split.splits = args.splits;
  auto class_training = datasets::ParseClassTraining(args.class_training);
  if (!class_training.ok()) {
    std::cerr << "cage eval: " << class_training.status().message() << "\n";
    return kExitUsage;
  }
  options.split.class_training = *class_training;
  options.split.seed = args.seed;
  options.jobs = args.jobs;
  options.vf.standardize_one_hot = args.vf_standardize_one_hot;
  // The evaluation preset (datasets::EvalPresetModelOptions); each field is overridable.
  options.model = datasets::EvalPresetModelOptions();
  if (args.epochs > 0) options.model.epochs = args.epochs;
  if (args.min_steps >= 0) options.model.min_steps = args.min_steps;
  if (args.batch_size > 0) options.model.batch_size = args.batch_size;
  if (args.learning_rate > 0) options.model.learning_rate = args.learning_rate;
  if (args.dropout >= 0) options.model.dropout = args.dropout;
  if (args.weight_decay >= 0) options.model.weight_decay = args.weight_decay;
  if (args.grasp_dims >= 0) options.model.features.grasp_descriptor_dims = args.grasp_dims;
  if (args.oov_rate >= 0) options.model.oov_rate = args.oov_rate;
  if (args.object_descriptor == "on") options.model.features.object_descriptor = true, options.model.ignore_object_descriptor = false;
  if (args.no_object_descriptor || args.object_descriptor == "off") options.model.ignore_object_descriptor = true;
  if (args.class_agnostic_head == "on") options.model.class_agnostic_head = true;
  else if (args.class_agnostic_head == "off") options.model.class_agnostic_head = false;
  if (args.semantics == "on") options.model.grasp_semantics = true;
  else if (args.semantics == "off") options.model.grasp_semantics = false;
  if (args.no_class) options.model.no_class = true;
  if (args.site_geometry == "on") options.model.site_geometry = true;
  else if (args.site_geometry == "off") options.model.site_geometry = false;
  if (args.invariant_geometry == "on") options.model.invariant_geometry = true;
  else if (args.invariant_geometry == "off") options.model.invariant_geometry = false;
  if (args.class_oov_rate >= 0) options.model.class_oov_rate = args.class_oov_rate;
  if (!args.crosses.empty()) {
    auto crosses = embeddings::ParseCrosses(args.crosses);
    if (!crosses.ok()) {
      std::cerr << "cage eval: --crosses: " << crosses.status().message() << "\n";
      return kExitUsage;
    }
    options.model.crosses = *crosses;
  }
  if (!args.add_crosses.empty()) {
    auto crosses = embeddings::ParseCrosses(args.add_crosses);
    if (!crosses.ok()) {
      std::cerr << "cage eval: --add-crosses: " << crosses.status().message() << "\n";
      return kExitUsage;
    }
    options.model.crosses.insert(options.model.crosses.end(), crosses->begin(), crosses->end());
  }
  auto part_rule = datasets::ParseGraspPartRule(args.part_rule);
  if (!part_rule.ok()) {
    std::cerr << "cage eval: --part-rule: " << part_rule.status().message() << "\n";
    return kExitUsage;
  }
  if (!args.hidden.empty()) {
    options.model.hidden.clear();
    for (const auto& w : SplitList(args.hidden)) {
      try {
        options.model.hidden.push_back(std::stoi(w));
      } catch (const std::exception&) {
        std::cerr << "cage eval: --hidden: not a width list: " << args.hidden << "\n";
        return kExitUsage;
      }
    }
  }

  if (args.select == "nested") options.candidates = datasets::TransferCandidates(options.model);

  auto vf_choice = datasets::VisualBaselineFeatures(args.vf_features);
  if (!vf_choice.ok()) {
    std::cerr << "cage eval: --vf-features: " << vf_choice.status().message() << "\n";
    return kExitUsage;
  }
  const embeddings::FeatureOptions vf_features = *vf_choice;
  auto fail = [](const Status& status) {
    std::cerr << "cage eval: " << status.ToString() << "\n";
    return kExitError;
  };
  // Both example sets of one graph: the model's features and VF's.
  auto extract = [&](const kg::TripleStore& store, embeddings::ExampleSet* model, embeddings::ExampleSet* vf) -> Status {
    CAGE_ASSIGN_OR_RETURN(*model, embeddings::ExtractExamples(store, options.model.features));
    CAGE_ASSIGN_OR_RETURN(*vf, embeddings::ExtractExamples(store, vf_features));
    return Status::Ok();
  };
  const bool train_test =
      !args.train_data.empty() || !args.test_data.empty() || !args.train_store.empty() || !args.test_store.empty();
  embeddings::ExampleSet model_set, baseline_set;
  std::vector<datasets::VocabularyGap> gaps;
  if (train_test) {
    if ((args.train_data.empty() == args.train_store.empty()) || (args.test_data.empty() == args.test_store.empty())) {
      std::cerr << "cage eval: a train-test evaluation needs one of --train-data / --train-store and one of "
                   "--test-data / --test-store\n";
      return kExitUsage;
    }
    if (!args.store.empty() || !args.data.empty()) {
      std::cerr << "cage eval: --store / --data do not go with --train-* / --test-*\n";
      return kExitUsage;
    }
    options.protocols = {datasets::Protocol::kTrainTest};
    embeddings::ExampleSet sides[2][2];  // [train, test][model, vf]
    const std::string* stores[2] = {&args.train_store, &args.test_store};
    const std::string* folders[2] = {&args.train_data, &args.test_data};
    for (int side = 0; side < 2; ++side) {
      auto graph = LoadGraph(*stores[side], *folders[side], *part_rule);
      if (!graph.ok()) return fail(graph.status().WithContext(side == 0 ? "training set" : "test set"));
      if (Status s = extract(**graph, &sides[side][0], &sides[side][1]); !s.ok())
        return fail(s.WithContext(side == 0 ? "training set" : "test set"));
    }
    auto merged = datasets::MergeTrainTest(sides[0][0], sides[1][0]);
    if (!merged.ok()) return fail(merged.status());
    auto merged_vf = datasets::MergeTrainTest(sides[0][1], sides[1][1]);
    if (!merged_vf.ok()) return fail(merged_vf.status());
    model_set = std::move(merged->set);
    baseline_set = std::move(merged_vf->set);
    options.split.first_test_context = merged->first_test_context;
    gaps = std::move(merged->gaps);
  } else {
    const std::string dir = args.data.empty() ? "../shared/datasets/sg14000" : args.data;
    auto graph = LoadGraph(args.store, dir, *part_rule);
    if (!graph.ok()) return fail(graph.status());
    if (Status s = extract(**graph, &model_set, &baseline_set); !s.ok()) return fail(s);
    if (model_set.size() == 0) {
      std::cerr << "cage eval: the store has no labelled grasps (cage:Label)\n";
      return kExitError;
    }
  }
  if (few_shot) return RunFewShotProtocol(args, options.model, model_set, start);

  auto report = [&] {
    std::unique_ptr<ProgressBar> real;
    return datasets::RunEvaluation(model_set, baseline_set, options,
                                   [&](size_t done, size_t total, const std::string& note) {
                                     if (!real) real = std::make_unique<ProgressBar>("eval", total);
                                     real->Update(done, note);
                                   });
  }();
  if (!report.ok()) {
    std::cerr << "cage eval: " << report.status().ToString() << "\n";
    return kExitError;
  }
  report->vocabulary_gaps = std::move(gaps);
  std::cout << datasets::FormatReportTable(*report);
  if (!args.json.empty()) {
    if (!WriteFile(args.json, datasets::ReportToJson(*report))) {
      std::cerr << "cage eval: cannot write " << args.json << "\n";
      return kExitError;
    }
    std::cout << "wrote " << args.json << "\n";
  }
  if (!args.plot.empty()) {
    if (!WriteFile(args.plot, datasets::ReportToSvg(*report))) {
      std::cerr << "cage eval: cannot write " << args.plot << "\n";
      return kExitError;
    }
    std::cout << "wrote " << args.plot << "\n";
  }
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::printf("wall time %.1f s (evaluation %.1f s, %d jobs)\n", wall, report->seconds, options.jobs);
  return kExitOk;
}

}  // namespace

void RegisterEvalCommands(CommandGroups& groups) {
  auto args = std::make_shared<EvalArgs>();
  CLI::App* cmd = groups.root->add_subcommand(
      "eval",
      "Evaluate Wide&Deep, its ablations and the paper's baselines (FT, VF, CA) on labelled contexts:\n"
      "context-aware, object-instance and object-class protocols, MAP ± std over seeded splits,\n"
      "paired t-test vs the best baseline (see docs/results.md)");
  auto* store = cmd->add_option("--store", args->store, "Graph store holding labelled contexts: a SQLite file or a postgresql:// URI");
  cmd->add_option("--data", args->data, "SG14000-R folder to import in memory instead of --store")
      ->excludes(store);
  cmd->add_option("--protocol", args->protocol,
                  "context | instance | class | class-all | all (the four; comma list allowed); --train-* / --test-* imply train-test;\n"
                  "few-shot: each class held out, k labels per held-out context taught (asked for by cage ask vs at random),\n"
                  "warm retraining, MAP of the grasps neither strategy taught (paired, with a t-test over contexts) and of\n"
                  "the grasps each did not teach (unpaired); on its own; --shots, --ask-criterion, --ask-choose, --warm-*")
      ->capture_default_str();
  cmd->add_option("--shots", args->shots, "few-shot: labels taught per held-out context, ascending comma list (0-20)")
      ->capture_default_str();
  cmd->add_option("--ask-criterion", args->ask_criterion,
                  "few-shot: how the asked labels are chosen: diverse (uncertainty of p(suitable), spread over the grasp sites),\n"
                  "diverse-task (the same, other contexts counted for the same task only), likely (p(suitable), spread the\n"
                  "same way), spread (the sites farthest from every label of the task, no model), cover (the sites covering\n"
                  "most of the grasps no label covers yet, no model), batch (k-means++ over the sites of every context of the\n"
                  "class at once, seeded, no model), importance (drawn by site density, each label weighted by the inverse\n"
                  "probability), distinct (per context of the class, the grasp with the fewest labels under its task,\n"
                  "then under any task, then the most typical; no model), change (expected model\n"
                  "change over the grasp sites), facts (uncertainty on site facts not yet taught), suitable or entropy")
      ->capture_default_str()
      ->check(CLI::IsMember({"diverse", "diverse-task", "likely", "spread", "cover", "batch", "importance", "distinct", "change", "facts",
                             "suitable", "entropy"}));
  cmd->add_option("--ask-choose", args->ask_choose,
                  "few-shot: choose the criterion per held-out class among these (comma list, e.g. diverse,change), on the\n"
                  "training classes only (each held out in turn from the others); replaces --ask-criterion");
  cmd->add_option("--ask-values", args->ask_values,
                  "few-shot diagnostic, instead of the protocol: what each single label is worth at k = 1 (every grasp\n"
                  "position taught in every held-out context in turn, AP of the context's other grasps before and after),\n"
                  "as JSON lines to this file; the --ask-choose criteria's first picks marked (datasets/few_shot.h)");
  cmd->add_option("--ask-radius", args->ask_radius, "few-shot, diverse: site distance (standard deviations) that counts as apart")
      ->capture_default_str()
      ->check(CLI::Range(1e-6, 1e6));
  cmd->add_option("--warm-epochs", args->warm_epochs, "few-shot: warm-retraining epochs")->capture_default_str()->check(CLI::Range(1, 1000));
  cmd->add_option("--warm-learning-rate", args->warm_learning_rate, "few-shot: warm-retraining learning rate")
      ->capture_default_str()
      ->check(CLI::Range(1e-9, 1.0));
  cmd->add_option("--taught-weight", args->taught_weight, "few-shot: times a taught label is repeated in the warm retraining")
      ->capture_default_str()
      ->check(CLI::Range(1, 1000));
  cmd->add_option("--warm-repeats", args->warm_repeats,
                  "few-shot: warm retrainings per strategy and k (seeds split seed + r), scores their mean (1 = as cage serve)")
      ->capture_default_str()
      ->check(CLI::Range(1, 100));
  cmd->add_option("--head-min-contexts", args->head_min_contexts,
                  "few-shot: labelled contexts from which a class is scored by the network, not the class-agnostic head\n"
                  "and its label memory (ClassAgnosticOptions::min_class_contexts; 0 = the model's default, 3)")
      ->check(CLI::Range(0, 1000000));
  cmd->add_option("--splits", args->splits, "Seeded splits per protocol (the class protocol fixes its own)")
      ->capture_default_str()->check(CLI::Range(1, 1000));
  cmd->add_option("--class-train", args->class_training,
                  "Class protocol: same-task = one split per (task, held-out class), trained on that task's\n"
                  "other classes (the release's code); all-tasks = one split per held-out class, trained on\n"
                  "the other classes under every task")
      ->capture_default_str()->check(CLI::IsMember({"same-task", "all-tasks"}));
  cmd->add_option("--methods", args->methods,
                  "Comma list of wd,no_head,wide,deep,no_state,no_task,no_pooling,no_dense,lr,ft,vf,ca (default: all but no_head, the network without its class-agnostic head)");
  cmd->add_option("--seed", args->seed, "Base seed of the splits and models")->capture_default_str();
  cmd->add_option("--epochs", args->epochs, "Override Wide&Deep training epochs (0 = eval preset, 30)")
      ->check(CLI::Range(0, 100000));
  cmd->add_option("--vf-features", args->vf_features,
                  "Dense features of the VF baseline: grasp | grasp+object | all (grasp, object scalars, ESF)")
      ->capture_default_str()->check(CLI::IsMember({"grasp", "grasp+object", "all"}));
  cmd->add_flag("--vf-standardize-one-hot", args->vf_standardize_one_hot,
               "VF: standardise the one-hot task/state columns too (instead of 0/1)");
  cmd->add_option("--min-steps", args->min_steps, "Override Wide&Deep's minimum optimiser steps per training")
      ->check(CLI::Range(0, 10000000));
  cmd->add_option("--batch-size", args->batch_size, "Override Wide&Deep mini-batch size (0 = eval preset, 128)")
      ->check(CLI::Range(0, 1000000));
  cmd->add_option("--learning-rate", args->learning_rate, "Override Wide&Deep Adam learning rate (0 = eval preset, 0.01)")
      ->check(CLI::Range(0.0, 10.0));
  cmd->add_option("--hidden", args->hidden, "Override Wide&Deep hidden widths (eval preset 64,32), e.g. 32,16");
  cmd->add_option("--dropout", args->dropout, "Override Wide&Deep dropout")->check(CLI::Range(0.0, 0.99));
  cmd->add_option("--weight-decay", args->weight_decay, "Override Wide&Deep L2 weight decay")->check(CLI::Range(0.0, 10.0));
  cmd->add_option("--grasp-dims", args->grasp_dims,
                  "Override how many leading grasp-descriptor entries Wide&Deep reads (preset 5 = the grasp's geometry; 0 = all 98)")
      ->check(CLI::Range(0, 100000));
  cmd->add_option("--oov-rate", args->oov_rate, "Override Wide&Deep out-of-vocabulary training rate")
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_flag("--no-object-descriptor", args->no_object_descriptor, "Wide&Deep: do not read object descriptors (the preset)");
  cmd->add_option("--object-descriptor", args->object_descriptor,
                  "Wide&Deep: read the object's shape descriptor (on | off; default off: with 32 objects it names them)")
      ->check(CLI::IsMember({"on", "off"}));
  cmd->add_option("--class-agnostic-head", args->class_agnostic_head,
                  "Wide&Deep: score an object class it never saw with its calibrated class-agnostic head (on | off; "
                  "default: the preset, on; docs/model.md)")
      ->check(CLI::IsMember({"on", "off"}));
  cmd->add_option("--semantics", args->semantics,
                  "Wide&Deep: use the class-agnostic grasp-site and shape facts (on | off; default: the preset)")
      ->check(CLI::IsMember({"on", "off"}));
  cmd->add_flag("--no-class", args->no_class, "Wide&Deep: do not use the object class at all");
  cmd->add_option("--site-geometry", args->site_geometry,
                  "Wide&Deep: add the grasp's site in the object's own frame to the deep input (on | off)")
      ->check(CLI::IsMember({"on", "off"}));
  cmd->add_option("--invariant-geometry", args->invariant_geometry,
                  "Wide&Deep: read the grasp's site in the object's own frame instead of its relative position, so that "
                  "mirroring an object's horizontal axes changes no input (on | off; default: the preset)")
      ->check(CLI::IsMember({"on", "off"}));
  cmd->add_option("--class-oov-rate", args->class_oov_rate,
                  "Wide&Deep: chance a training row's class is replaced by out-of-vocabulary")
      ->check(CLI::Range(0.0, 1.0));
  cmd->add_option("--crosses", args->crosses,
                  "Wide&Deep crosses, replacing the preset: comma list of names (task_x_region, ...), "
                  "'semantic' for all crosses over the grasp-site facts, or none");
  cmd->add_option("--add-crosses", args->add_crosses, "Wide&Deep crosses added to the preset (same names)");
  cmd->add_option("--select", args->select,
                  "Wide&Deep setting of the class and train-test protocols: nested (chosen per split by "
                  "leave-one-class-out inside its training classes) or preset")
      ->capture_default_str()
      ->check(CLI::IsMember({"nested", "preset"}));
  cmd->add_option("--train-data", args->train_data, "Train-test evaluation: SG14000-layout folder to train on");
  cmd->add_option("--test-data", args->test_data, "Train-test evaluation: SG14000-layout folder to test on");
  cmd->add_option("--train-store", args->train_store, "Train-test evaluation: graph store to train on");
  cmd->add_option("--test-store", args->test_store, "Train-test evaluation: graph store to test on");
  cmd->add_option("--part-rule", args->part_rule,
                  "With --data: grasp -> part rule of the import, v1 (sg14000-geometric-v1) or v2 (grasp-site-v2)")
      ->capture_default_str();
  cmd->add_option("--json", args->json, "Write every number as JSON");
  cmd->add_option("--plot", args->plot, "Write a bar chart (SVG)");
  cmd->add_option("--jobs", args->jobs, "Threads over splits")->capture_default_str()->check(CLI::Range(1, 64));
  cmd->callback([args] { ExitWith(RunEval(*args)); });
}

}  // namespace cage::cli
