#include "cage/kg/grasp_semantics.h"

#include <cmath>

#include <gtest/gtest.h>

#include "cage/kg/query.h"
#include "cage/kg/vocabulary.h"

namespace cage::kg {
namespace {

GraspGeometry At(double p0, double p1, double p2, double angle = 0, double distance = 0) {
  GraspGeometry g;
  g.relative_position = {p0, p1, p2};
  g.opening_angle = angle;
  g.opening_distance = distance;
  return g;
}

ShapeDescriptor Shape(double e0, double e1, double volume, bool opening) {
  ShapeDescriptor s;
  s.elongatedness_0 = e0;
  s.elongatedness_1 = e1;
  s.volume_cm3 = volume;
  s.opening = opening;
  return s;
}

TEST(GraspSemantics, HeightRegionsFollowTheVerticalCoordinate) {
  // A bowl-like object lying as SG14000 records it: the vertical is the shortest extent (entry 2).
  std::vector<GraspGeometry> g = {At(0, 0, 0.45), At(0, 0, 0.2), At(0, 0, 0.0), At(0, 0, -0.2), At(0, 0, -0.45)};
  GraspSemanticsOptions o;
  o.vertical_axis = 2;
  auto s = DeriveGraspSemantics(Shape(0.95, 0.4, 1500, true), g, o);
  ASSERT_TRUE(s.ok()) << s.status().ToString();
  ASSERT_EQ(s->grasps.size(), 5u);
  EXPECT_EQ(s->grasps[0].region, HeightRegion::kRim);
  EXPECT_EQ(s->grasps[1].region, HeightRegion::kUpper);
  EXPECT_EQ(s->grasps[2].region, HeightRegion::kMiddle);
  EXPECT_EQ(s->grasps[3].region, HeightRegion::kLower);
  EXPECT_EQ(s->grasps[4].region, HeightRegion::kBase);
  EXPECT_DOUBLE_EQ(s->grasps[1].height, 0.2);
}

TEST(GraspSemantics, ApproachOnlyForObjectsWithAnOpening) {
  std::vector<GraspGeometry> g = {At(0, 0, 0, 0.9), At(0, 0, 0, 0.1), At(0, 0, 0, -0.8)};
  GraspSemanticsOptions o;
  o.vertical_axis = 2;
  auto container = DeriveGraspSemantics(Shape(0.95, 0.4, 1500, true), g, o);
  ASSERT_TRUE(container.ok());
  EXPECT_EQ(container->grasps[0].approach, Approach::kAbove);
  EXPECT_EQ(container->grasps[1].approach, Approach::kSide);
  EXPECT_EQ(container->grasps[2].approach, Approach::kBelow);
  auto solid = DeriveGraspSemantics(Shape(0.95, 0.4, 1500, false), g, o);
  ASSERT_TRUE(solid.ok());
  for (const auto& f : solid->grasps) EXPECT_EQ(f.approach, Approach::kUnknown);
  EXPECT_EQ(LocalName(Approach::kUnknown), "");  // so no fact is written
}

TEST(GraspSemantics, ShapeFactsFromTheExtents) {
  GraspSemanticsOptions vertical0;
  vertical0.vertical_axis = 0;
  auto tall = DeriveGraspSemantics(Shape(0.35, 0.3, 900, true), {}, vertical0);
  ASSERT_TRUE(tall.ok());
  EXPECT_EQ(tall->object.upright, UprightShape::kTall);
  EXPECT_EQ(tall->object.footprint, Footprint::kCompact);  // 0.3 / 0.35 = 0.86 >= 0.75
  EXPECT_TRUE(tall->object.container);
  EXPECT_EQ(tall->object.size, SizeClass::kSmall);
  GraspSemanticsOptions vertical2;
  vertical2.vertical_axis = 2;
  auto flat = DeriveGraspSemantics(Shape(0.5, 0.1, 5000, false), {}, vertical2);
  ASSERT_TRUE(flat.ok());
  EXPECT_EQ(flat->object.upright, UprightShape::kFlat);
  EXPECT_EQ(flat->object.footprint, Footprint::kElongated);
  EXPECT_FALSE(flat->object.container);
  EXPECT_EQ(flat->object.size, SizeClass::kLarge);
  EXPECT_DOUBLE_EQ(flat->object.horizontal_ratio, 0.5);
  auto squat = DeriveGraspSemantics(Shape(0.95, 0.4, 1500, true), {}, vertical2);
  ASSERT_TRUE(squat.ok());
  EXPECT_EQ(squat->object.upright, UprightShape::kSquat);
  EXPECT_EQ(squat->object.size, SizeClass::kMedium);
}

TEST(GraspSemantics, VerticalAxisFromTheOpeningDistance) {
  // The opening distance is an affine function of entry 0: entry 0 is vertical (a bottle).
  std::vector<GraspGeometry> g;
  for (double v : {-0.3, -0.1, 0.1, 0.3, 0.45}) g.push_back(At(v, 0.1 * (v > 0 ? 1 : -1), 0.2 * v * v, 0.1, 0.2 * v + 0.01));
  auto s = DeriveGraspSemantics(Shape(0.35, 0.3, 900, true), g);
  ASSERT_TRUE(s.ok());
  EXPECT_EQ(s->object.vertical_axis, 0);
  EXPECT_TRUE(s->object.vertical_from_opening);
  EXPECT_EQ(s->object.upright, UprightShape::kTall);
  EXPECT_EQ(s->grasps[4].region, HeightRegion::kRim);
  // Without an opening there is nothing to correlate with: the object lies flat (entry 2 up).
  auto flat = DeriveGraspSemantics(Shape(0.35, 0.3, 900, false), g);
  ASSERT_TRUE(flat.ok());
  EXPECT_EQ(flat->object.vertical_axis, 2);
  EXPECT_FALSE(flat->object.vertical_from_opening);
}

// A pan: a round body at the +x end, a thin handle sticking out towards -x.
std::vector<GraspGeometry> Pan(double sign) {
  std::vector<GraspGeometry> g;
  for (double y : {-0.4, -0.2, 0.0, 0.2, 0.4}) g.push_back(At(sign * 0.3, y, 0.45, 0.9));   // rim of the body
  for (double x : {-0.45, -0.35, -0.25}) g.push_back(At(sign * x, 0.02, 0.4, 0.9));         // along the handle
  return g;
}

TEST(GraspSemantics, ProtrusionAndLongAxisFollowTheGeometryNotTheAxisSign) {
  GraspSemanticsOptions o;
  o.vertical_axis = 2;
  for (double sign : {1.0, -1.0}) {
    auto s = DeriveGraspSemantics(Shape(0.5, 0.12, 3000, true), Pan(sign), o);
    ASSERT_TRUE(s.ok());
    EXPECT_EQ(s->object.footprint, Footprint::kElongated);
    EXPECT_EQ(s->object.long_axis, 0);
    EXPECT_EQ(s->object.long_axis_sign, sign > 0 ? 1 : -1) << "the wide (body) end is positive";
    for (int i = 0; i < 5; ++i) {
      EXPECT_EQ(s->grasps[i].protrusion, Protrusion::kOnMainBody) << i;
      EXPECT_EQ(s->grasps[i].along, AxisPosition::kWideEnd) << i;
    }
    for (int i = 5; i < 8; ++i) EXPECT_EQ(s->grasps[i].protrusion, Protrusion::kProtruding) << i;
    EXPECT_EQ(s->grasps[5].along, AxisPosition::kNarrowEnd);
    EXPECT_EQ(s->grasps[7].along, AxisPosition::kMiddle);
  }
  // A compact footprint has nothing sticking out and no long axis.
  auto bowl = DeriveGraspSemantics(Shape(0.95, 0.4, 1500, true), Pan(1), o);
  ASSERT_TRUE(bowl.ok());
  ASSERT_EQ(bowl->grasps.size(), 8u) << "one set of facts per grasp";
  for (const auto& f : bowl->grasps) {
    EXPECT_EQ(f.protrusion, Protrusion::kOnMainBody);
    EXPECT_EQ(f.along, AxisPosition::kUnknown);
  }
}

TEST(GraspSemantics, BadInputIsInvalidArgument) {
  std::vector<GraspGeometry> g = {At(0, std::nan(""), 0)};
  EXPECT_EQ(DeriveGraspSemantics(Shape(0.9, 0.4, 1, true), g).status().code(), StatusCode::kInvalidArgument);
  GraspSemanticsOptions o;
  o.vertical_axis = 3;
  EXPECT_EQ(DeriveGraspSemantics(Shape(0.9, 0.4, 1, true), {}, o).status().code(), StatusCode::kInvalidArgument);
  const float short_descriptor[3] = {0, 0, 0};
  EXPECT_EQ(GraspGeometry::FromSg14000(short_descriptor).status().code(), StatusCode::kInvalidArgument);
  const float bad_ratio[6] = {0, 0, 1.5f, 0.2f, 10, 1};
  EXPECT_EQ(ShapeDescriptor::FromSg14000(bad_ratio).status().code(), StatusCode::kInvalidArgument);
  const float ok[6] = {0.1f, 0.2f, 0.9f, 0.4f, 1200, 1};
  auto shape = ShapeDescriptor::FromSg14000(ok);
  ASSERT_TRUE(shape.ok());
  EXPECT_TRUE(shape->opening);
  EXPECT_DOUBLE_EQ(shape->volume_cm3, 1200);
}

TEST(GraspPartRuleV2, PartsFromTheSiteFacts) {
  GraspSemanticsOptions o;
  o.vertical_axis = 2;
  // Pan with a handle part: the handle grasps go to it, the rim grasps to the contain part.
  auto pan = DeriveGraspSemantics(Shape(0.5, 0.12, 3000, true), Pan(1), o);
  ASSERT_TRUE(pan.ok());
  const std::vector<std::string> pan_parts = {"contain", "grasp"};
  EXPECT_EQ(AssignPartsBySite(pan_parts, *pan), (std::vector<int>{0, 0, 0, 0, 0, 1, 1, 1}));
  // A mug: rim -> opening, sticking out -> handle, the rest -> body.
  const std::vector<std::string> mug_parts = {"body", "opening", "handle"};
  std::vector<GraspGeometry> mug = {At(0.3, 0.3, 0.45, 0.9), At(0.3, -0.3, 0.1, 0.1), At(-0.45, 0.0, 0.1, 0.1)};
  for (double y : {-0.4, 0.4}) mug.push_back(At(0.2, y, -0.1, 0.1));  // widen the body end
  auto m = DeriveGraspSemantics(Shape(0.7, 0.65, 800, true), mug, o);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(AssignPartsBySite(mug_parts, *m), (std::vector<int>{1, 0, 2, 0, 0}));
  // A bottle lists (contain, grasp) and nothing protrudes: the rest is the body one holds.
  const std::vector<std::string> bottle_parts = {"contain", "grasp"};
  std::vector<GraspGeometry> bottle = {At(0.45, 0, 0, 0.2), At(0.0, 0.1, 0.1, 0.1), At(-0.3, -0.1, -0.1, 0.0)};
  GraspSemanticsOptions up0;
  up0.vertical_axis = 0;
  auto b = DeriveGraspSemantics(Shape(0.35, 0.33, 900, true), bottle, up0);
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(AssignPartsBySite(bottle_parts, *b), (std::vector<int>{0, 1, 1}));
  // No parts: -1 for every grasp.
  EXPECT_EQ(AssignPartsBySite({}, *b), std::vector<int>(3, -1));
}

TEST(GraspSemantics, FactsAreSchemaValidInferredTriples) {
  GraspSemanticsOptions o;
  o.vertical_axis = 2;
  auto s = DeriveGraspSemantics(Shape(0.5, 0.12, 3000, true), Pan(1), o);
  ASSERT_TRUE(s.ok());
  auto store = TripleStore::InMemory();
  Batch b;
  const Term obj = vocab::Node("pan_1");
  b.Add(obj, vocab::Type(), vocab::Node(vocab::kObject));
  std::vector<Term> grasps;
  for (size_t i = 0; i < s->grasps.size(); ++i) {
    grasps.push_back(vocab::Node("pan_1_grasp_" + std::to_string(i)));
    b.Add(grasps.back(), vocab::Type(), vocab::Node(vocab::kGrasp));
    b.Add(grasps.back(), vocab::Node(vocab::kGraspOf), obj);
  }
  AddGraspSemanticsFacts(*s, obj, grasps, {}, &b);
  ASSERT_TRUE(store->Apply(b).ok());
  EXPECT_EQ(store->Object(obj, vocab::Node(vocab::kUprightShapeP)), vocab::Node("shape_flat"));
  EXPECT_EQ(store->Object(obj, vocab::Node(vocab::kContainmentP)), vocab::Node("hollow_container"));
  EXPECT_EQ(store->Object(grasps[6], vocab::Node(vocab::kProtrusionP)), vocab::Node("protruding"));
  EXPECT_EQ(store->Object(grasps[0], vocab::Node(vocab::kHeightRegionP)), vocab::Node("region_rim"));
  auto site = store->Object(grasps[0], vocab::Node(vocab::kSiteGeometryP));
  ASSERT_TRUE(site.has_value());
  EXPECT_EQ(site->vector().size(), kSiteGeometrySize);
  for (const Statement& st : store->StatementsAbout(grasps[0]))
    if (st.predicate == vocab::Node(vocab::kApproachP)) {
      EXPECT_EQ(st.provenance.origin, Origin::kInferred);
      EXPECT_EQ(st.provenance.source, "rule:grasp-geometry-v1");
    }
}

TEST(GraspSemantics, DescriptionCitesTheTransferableFacts) {
  EXPECT_EQ(DescribeGraspSite({.approach = "approach_side", .region = "region_upper", .upright = "shape_tall",
                               .containment = "hollow_container"}),
            "side grasp below the rim of a tall container");
  EXPECT_EQ(DescribeGraspSite({.approach = "approach_above", .region = "region_rim", .upright = "shape_squat",
                               .containment = "hollow_container"}),
            "grasp from above at the rim of a squat container");
  EXPECT_EQ(DescribeGraspSite({.region = "region_middle", .protrusion = "protruding", .along = "long_axis_narrow_end",
                               .upright = "shape_flat", .footprint = "footprint_elongated", .containment = "non_container"}),
            "grasp halfway up, on a part sticking out of the main body (handle-like), at the narrow end of a flat, "
            "elongated object");
  EXPECT_EQ(DescribeGraspSite({}), "grasp");
}

}  // namespace
}  // namespace cage::kg
