// cage.perceive: an RGB-D capture or a point cloud -> the perceived object (parts, grasps as
// NumPy poses), optionally written to a store: `cage perceive` as a function
// (perception/pipeline.h). The pipeline runs without the GIL.
#include <algorithm>
#include <limits>
#include <mutex>

#include <pybind11/numpy.h>
#include <pybind11/stl.h>

#include "arrays.h"
#include "cage/perception/io.h"
#include "cage/kg/vocabulary.h"
#include "cage/perception/pipeline.h"
#include "status_py.h"
#include "store_py.h"

namespace cage::python {

namespace py = pybind11;
using namespace cage::perception;

namespace {

template <typename T>
py::array_t<T> Owned(std::vector<T> values, std::vector<py::ssize_t> shape) {
  auto* owned = new std::vector<T>(std::move(values));
  py::capsule free_it(owned, [](void* p) { delete static_cast<std::vector<T>*>(p); });
  return py::array_t<T>(shape, owned->data(), free_it);
}

Cloud CloudFromArray(const py::handle& obj) {
  auto a = RealMatrix(obj, "perceive: cloud", 3, "N x 3 (x y z, metres, z up)");
  Cloud c;
  c.points.resize(static_cast<size_t>(a.shape(0)));
  const double* p = a.data();
  for (auto& q : c.points) {
    q = Eigen::Vector3f(static_cast<float>(p[0]), static_cast<float>(p[1]), static_cast<float>(p[2]));
    p += 3;
  }
  return c;
}

py::dict ObjectDict(const PerceivedObject& obj) {
  py::dict d;
  d["object_class"] = obj.object_class;
  d["source"] = obj.input_source;
  d["from_cut_out"] = obj.from_cut_out;
  d["scene_points"] = obj.scene_points;
  std::vector<float> points;
  points.reserve(obj.object.size() * 3);
  for (const auto& p : obj.object.points) points.insert(points.end(), {p.x(), p.y(), p.z()});
  d["points"] = Owned(std::move(points), {static_cast<py::ssize_t>(obj.object.size()), 3});
  d["labels"] = Owned(std::vector<int32_t>(obj.parts.labels.begin(), obj.parts.labels.end()),
                      {static_cast<py::ssize_t>(obj.parts.labels.size())});
  py::list parts;
  for (const auto& p : obj.parts.parts) {
    py::dict part;
    part["name"] = p.name;
    part["affordance"] = p.affordance;
    part["material"] = p.material;
    part["points"] = p.indices.size();
    part["centroid"] = py::make_tuple(p.centroid.x(), p.centroid.y(), p.centroid.z());
    parts.append(part);
  }
  d["parts"] = parts;
  const size_t n = obj.grasps.size();
  std::vector<double> poses;
  poses.reserve(n * 7);
  std::vector<int64_t> index;
  std::vector<double> width;
  py::list on_part;
  size_t dims = 0;
  for (const auto& g : obj.grasps) dims = std::max(dims, g.descriptor.size());
  std::vector<float> descriptors(n * dims, std::numeric_limits<float>::quiet_NaN());
  for (size_t i = 0; i < n; ++i) {
    const Grasp& g = obj.grasps[i];
    const std::vector<float> pose = g.PoseVector();  // x y z qw qx qy qz
    poses.insert(poses.end(), pose.begin(), pose.end());
    index.push_back(g.index);
    width.push_back(g.width);
    on_part.append(g.part >= 0 && static_cast<size_t>(g.part) < obj.parts.parts.size()
                       ? py::object(py::str(obj.parts.parts[static_cast<size_t>(g.part)].name))
                       : py::object(py::none()));
    std::copy(g.descriptor.begin(), g.descriptor.end(), descriptors.begin() + static_cast<std::ptrdiff_t>(i * dims));
  }
  py::dict grasps;
  grasps["poses"] = Owned(std::move(poses), {static_cast<py::ssize_t>(n), 7});
  grasps["index"] = Owned(std::move(index), {static_cast<py::ssize_t>(n)});
  grasps["width"] = Owned(std::move(width), {static_cast<py::ssize_t>(n)});
  grasps["part"] = on_part;
  grasps["descriptors"] = Owned(std::move(descriptors), {static_cast<py::ssize_t>(n), static_cast<py::ssize_t>(dims)});
  d["grasps"] = grasps;
  d["object_descriptor"] = Owned(std::vector<float>(obj.object_descriptor), {static_cast<py::ssize_t>(obj.object_descriptor.size())});
  py::dict timings;
  for (const auto& t : obj.timings) timings[py::str(t.stage)] = t.milliseconds;
  d["timings_ms"] = timings;
  d["notes"] = obj.notes;
  d["report"] = PerceptionReport(obj);
  return d;
}

py::dict Perceive(const py::object& rgbd, const py::object& cloud, const std::string& object_class,
                  const std::string& grasps_csv, int sample, uint64_t seed, bool descriptors, const std::string& materials,
                  const py::object& store_obj, const std::string& id, const std::string& pose_frame) {
  if (rgbd.is_none() == cloud.is_none()) ThrowInvalid("perceive: give rgbd= (a capture folder) or cloud= (a file or an N x 3 array)");
  if (object_class.empty()) ThrowInvalid("perceive: object_class= is required (\"mug\", \"pan\", \"spatula\", ...)");
  if (sample < 1) ThrowInvalid("perceive: sample must be >= 1, got " + std::to_string(sample));
  std::shared_ptr<StoreHandle> store;
  if (!store_obj.is_none()) {
    store = StoreOf(store_obj, "perceive: store");
    if (id.empty()) ThrowInvalid("perceive: writing to a store needs id= (the object's node, e.g. \"perceived_mug_1\")");
  }
  PerceptionInput in;
  std::string rgbd_dir, cloud_path;
  if (!rgbd.is_none()) rgbd_dir = py::str(rgbd);  // str or pathlib.Path
  else if (py::isinstance<py::str>(cloud) || py::hasattr(cloud, "__fspath__")) cloud_path = py::str(cloud);
  else {
    in.cloud = CloudFromArray(cloud);
    in.source = "<array>";
  }
  PerceptionOptions opt;
  opt.object_class = object_class;
  opt.grasps_csv = grasps_csv;
  opt.sampler.count = sample;
  opt.sampler.seed = seed;
  opt.scene.seed = seed;
  opt.compute_descriptors = descriptors;
  py::dict written;
  StatusOr<PerceivedObject> obj = InternalError("unset");
  {
    py::gil_scoped_release nogil;
    if (!rgbd_dir.empty()) in.frame = Unwrap(LoadRgbdFolder(rgbd_dir));
    if (!cloud_path.empty()) {
      in.cloud = Unwrap(LoadCloudFile(cloud_path));
      in.source = cloud_path;
    }
    if (!materials.empty()) opt.materials = Unwrap(ParseMaterialLabels(materials));
    obj = Perceive(in, opt);
  }
  PerceivedObject& o = [&]() -> PerceivedObject& {
    if (!obj.ok()) ThrowStatus(obj.status());
    return *obj;
  }();
  py::dict d = ObjectDict(o);
  if (store) {
    kg::ApplySummary summary;
    size_t facts = 0;
    {
      py::gil_scoped_release nogil;
      kg::Batch batch = Unwrap(ToGraphBatch(o, {.id = id, .pose_frame = pose_frame}));
      facts = batch.size();
      std::unique_lock lock(store->mu);
      ThrowIfError(store->store->Apply(ReplacingBatch(*store->store, id, batch), &summary));
    }
    written["node"] = kg::vocab::Node(id).ToCompact();
    written["facts"] = facts;
    written["added"] = summary.added;
    written["unchanged"] = summary.unchanged;
    written["removed"] = summary.removed;
    d["written"] = written;
  } else {
    d["written"] = py::none();
  }
  return d;
}

}  // namespace

void RegisterPerceive(py::module_& m) {
  m.def("perceive", &Perceive, py::kw_only(), py::arg("rgbd") = py::none(), py::arg("cloud") = py::none(),
        py::arg("object_class") = "", py::arg("grasps_csv") = "", py::arg("sample") = 50, py::arg("seed") = 7,
        py::arg("descriptors") = true, py::arg("materials") = "", py::arg("store") = py::none(), py::arg("id") = "",
        py::arg("pose_frame") = "world",
        R"(Perceives one object, as `cage perceive` does (docs/perception.md): from rgbd= (a capture
folder: depth.png, camera.json, ...) or cloud= (a .pcd / .ply file, or an N x 3 array in a
z-up world frame), for object_class ("mug", "pan", "spatula", ...). Grasps are read from
grasps_csv or `sample` antipodal grasps are sampled (seeded by `seed`); materials= gives
labels ("handle=plastic,ceramic"). Runs without the GIL.

Returns a dict: object_class, source, from_cut_out, scene_points, points (N x 3 float32, the
object's cloud), labels (N int32: part index per point, -1 none), parts ([{name, affordance,
material, points, centroid}]), grasps ({poses: G x 7 float64 x y z qw qx qy qz, index, width,
part: [name or None], descriptors: G x D float32}), object_descriptor, timings_ms, notes,
report (the text `cage perceive` prints) and written: with store= (and id=), the object's facts
replace what the store held about cage:<id> — {node, facts, added, unchanged, removed} — else
None. Its grasps can then be ranked by id: ranker.rank(task=..., object="cage:<id>").
A failing stage raises the cage.Error of its code, the message naming the stage.)");
}

}  // namespace cage::python
