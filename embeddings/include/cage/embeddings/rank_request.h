// The rank request/reply model shared by the offline ranker (`cage rank --offline`) and the DDS
// service (api/idl/cage.idl mirrors these structs field for field). Plain data, except that
// explanation traces are views into one shared text (TraceText below): a trace travels over
// the wire as it is, its text as one pool.
//
// JSON form of a request (the file `cage rank --request REQ.json` reads):
//   {
//     "task": "pour", "state": "hot",              // state optional ("" = none)
//     "object": {"id": "cage:sg14000_obj_12"}       // an object in the store, or inline:
//     "object": {"class": "mug", "material": "ceramic",
//                "parts": [{"id": "body", "affordance": "contain", "material": "ceramic"},
//                          {"id": "handle", "affordance": "handle"}],
//                "descriptor": [...]},              // optional dense object features
//     "grasps": [{"id": "g0", "position": [x, y, z], "orientation": [qw, qx, qy, qz],
//                 "frame": "world",                 // optional: the frame of the pose
//                 "part": "handle",                 // optional
//                 "descriptor": [...]}],            // optional dense grasp features
//                                                   // omitted or [] with an object id: the
//                                                   // object's stored grasps (see below)
//     "top_k": 5,                                   // 0 = all
//     "explain": true,
//     "reject_threshold": 0.01
//   }
// Vocabulary terms may be written as "pour" or "cage:pour".
//
// Ranking what the graph holds: a request that names a stored object and gives no grasps
// ranks every grasp the store holds for it (`?g cage:graspOf <object>`, in cage:graspIndex
// order), each with its stored part (cage:onPart), descriptor and pose (cage:pose in the frame
// cage:poseFrame names); the candidates are named by their node ("cage:perceived_mug_1_grasp_3")
// and rank exactly as the same grasps would inline (StoredGraspCandidates in features.h reads
// them; the Ranker ranks them as the request's candidates).
// Every ranked grasp carries its pose, so that a robot can execute the one it picks.
#pragma once
// The model is split by job: request.h (the request and its bounds), reply.h (replies and
// traces), request_validation.h (one validation), request_json.h (JSON); this header includes
// them all.
#include "cage/embeddings/reply.h"
#include "cage/embeddings/request.h"
#include "cage/embeddings/request_json.h"
#include "cage/embeddings/request_validation.h"
