// Bindings for rpdhmm/frames.hpp. Types, anchorings and pins cross as their
// names ("C1", "origin", "frame"); absent points as empty arrays.
#include "rpdhmm/frames.hpp"

#include <optional>

#include "bindings.hpp"

namespace rpdhmm {
namespace python {

namespace {

py::dict generation_dict(GenerationInput&& g) {
  const Index D = g.means.cols();
  py::dict out;
  out["means"] = std::move(g.means);
  out["covars"] = to_block_array(g.covars, D);
  out["precisions"] = to_block_array(g.precisions, D);
  out["state_index"] = std::move(g.state_index);
  out["num_positions"] = g.num_positions;
  return out;
}

// f(type, args...) with the type given by its name ("C1" .. "C6").
template <class Result, class... Args>
auto by_type_name(Result (*f)(FrameType, Args...)) {
  return [f](const std::string& type, Args... args) { return f(parse_frame_type(type), args...); };
}

// The start frame of generation_input / with_start_frame: both arrays or neither.
StartFrame start_frame_of(const std::optional<MatrixCRef>& means,
                          const std::optional<DoubleArray>& covars, const char* function) {
  StartFrame s;
  RPDHMM_CHECK_ARG(means.has_value() == covars.has_value(), function, "start_means",
                   "start_means and start_covars together (or neither)",
                   (means ? "no start_covars" : "no start_means"));
  if (!means) return s;
  RPDHMM_CHECK_ARG(means->rows() >= 1, function, "start_means", "one row per state",
                   "shape " << detail::shape_str(means->rows(), means->cols()));
  s.means = *means;
  s.covars = block_stack(*covars, function, "start_covars", means->cols());
  return s;
}

}  // namespace

void bind_frames(py::module_& m) {
  py::class_<Frame>(m, "Frame",
                    "An intrinsic coordinate system (paper Sec. III-B): p' = R^T (p - origin).")
      .def_property_readonly(
          "type", [](const Frame& f) { return std::string(frame_type_name(f.type)); },
          "'C1' .. 'C6'.")
      .def_property_readonly(
          "R", [](const Frame& f) { return f.R; },
          "(m, m) orthogonal matrix; column j is intrinsic axis j in world coordinates.")
      .def_property_readonly(
          "origin", [](const Frame& f) { return f.origin; }, "The origin o in world coordinates.")
      .def_property_readonly(
          "valid", [](const Frame& f) { return f.valid; },
          "False for a degenerate candidate (see why).")
      .def_property_readonly(
          "why", [](const Frame& f) { return f.why; }, "Why the candidate is degenerate, or ''.")
      .def_property_readonly("dim", &Frame::dim, "m, the number of coordinates.")
      .def("__repr__",
           [](const Frame& f) {
             std::string s = "Frame(type='" + std::string(frame_type_name(f.type)) +
                             "', R=" + py::repr(py::cast(f.R)).cast<std::string>() +
                             ", origin=" + py::repr(py::cast(f.origin)).cast<std::string>();
             if (!f.valid)
               s += ", valid=False, why=" + py::repr(py::str(f.why)).cast<std::string>();
             return s + ")";
           })
      .def(py::pickle(
          [](const Frame& f) {
            return py::make_tuple(std::string(frame_type_name(f.type)), f.R, f.origin, f.valid,
                                  f.why);
          },
          [](py::tuple t) {
            RPDHMM_CHECK_ARG(t.size() == 5, "Frame", "state", "a 5-tuple",
                             "a tuple of " << t.size());
            Frame f;
            f.type = parse_frame_type(t[0].cast<std::string>());
            f.R = t[1].cast<RowMatrixXd>();
            f.origin = t[2].cast<VectorXd>();
            f.valid = t[3].cast<bool>();
            f.why = t[4].cast<std::string>();
            return f;
          }));

  m.def("make_frame", by_type_name(&make_frame), py::arg("type"), py::arg("x_first"),
        py::arg("x_ref"), py::arg("center"), py::arg("heading") = kNoHeading,
        "The frame of a type for x_first, x_ref (C1, C2; the pair x_a then x_b, 2m entries, for "
        "C5, C6) and center (C4); unused points empty. "
        "heading: the reference object's heading for C1 (radians; the yaw about z in 3-D, "
        "the angle in the image plane in 2-D), NaN for none.");
  m.def("candidate_frames", by_type_name(&candidate_frames), py::arg("type"), py::arg("x_first"),
        py::arg("candidates"), py::arg("center"), py::arg("headings") = VectorXd(),
        "One frame per row of candidates (C, m; (C, 2m) pairs for C5, C6); headings empty or (C,), "
        "NaN for none.");
  m.def("frame_reference_count", by_type_name(&frame_reference_count), py::arg("type"),
        "How many estimated references a type has: 0 (C3, C4), 1 (C1, C2), 2 (C5, C6).");

  m.def("to_intrinsic", &to_intrinsic, py::arg("frame"), py::arg("x"),
        "(T, m) positions, world -> intrinsic: (p - o)^T R.");
  m.def("to_world", &to_world, py::arg("frame"), py::arg("x"),
        "(T, m) positions, intrinsic -> world: p'^T R^T + o^T.");
  m.def("features_to_intrinsic", &features_to_intrinsic, py::arg("frame"), py::arg("features"),
        py::arg("windows"), "(F, K*m) features, world -> intrinsic: R^T (xi^(k) - c_k o).");
  m.def("features_to_world", &features_to_world, py::arg("frame"), py::arg("features"),
        py::arg("windows"), "(F, K*m) features, intrinsic -> world: R xi'^(k) + c_k o.");

  m.def(
      "candidate_features",
      [](const std::string& type, const MatrixCRef& features, const VectorCRef& x_first,
         const MatrixCRef& candidates, const VectorCRef& center, const DeltaWindows& windows,
         const VectorCRef& headings) {
        const FrameType t = parse_frame_type(type);
        CandidateFeatures cf;
        {
          py::gil_scoped_release release;
          cf = candidate_features(t, features, x_first, candidates, center, windows, headings);
        }
        const Index C = candidates.rows(), F = features.rows(), D = features.cols();
        // Moving the Eigen result hands its buffer to NumPy without a copy.
        py::array out = py::cast(std::move(cf.features));
        py::array_t<bool> valid(C);
        for (Index c = 0; c < C; ++c) valid.mutable_at(c) = cf.valid[static_cast<size_t>(c)];
        out = out.attr("reshape")(C, F, D);
        return py::make_tuple(out, valid, cf.why);
      },
      py::arg("type"), py::arg("features"), py::arg("x_first"), py::arg("candidates"),
      py::arg("center"), py::arg("windows"), py::arg("headings") = VectorXd(),
      "Intrinsic features in every candidate frame: ((C, F, K*m), valid (C,), why [C]); "
      "headings empty or (C,), NaN for none.");

  m.def(
      "model_to_world",
      [](const Frame& frame, const MatrixCRef& means, const DoubleArray& covars,
         const DeltaWindows& windows, const std::string& anchoring, const VectorCRef& x_traj) {
        const Anchoring a = parse_anchoring(anchoring);
        const auto S = block_stack(covars, "model_to_world", "covars", means.cols());
        WorldModel w;
        {
          py::gil_scoped_release release;
          w = model_to_world(frame, means, S, windows, a, x_traj);
        }
        const Index D = w.means.cols();
        return py::make_tuple(std::move(w.means), to_block_array(w.covars, D));
      },
      py::arg("frame"), py::arg("means"), py::arg("covars"), py::arg("windows"),
      py::arg("anchoring"), py::arg("x_traj"),
      "Model means (N, K*m) and covariances (N, K*m, K*m) to the world (eq. 12-14).");

  m.def(
      "pin_start",
      [](const MatrixCRef& means, const DoubleArray& covars, const IndexVectorCRef& durations,
         const VectorCRef& x_traj, const DeltaWindows& windows, const std::string& pin,
         double eps) {
        const StartPin p = parse_start_pin(pin);
        const auto S = block_stack(covars, "pin_start", "covars", means.cols());
        GenerationInput g;
        {
          py::gil_scoped_release release;
          g = pin_start(means, S, durations, x_traj, windows, p, eps);
        }
        return generation_dict(std::move(g));
      },
      py::arg("means"), py::arg("covars"), py::arg("durations"), py::arg("x_traj"),
      py::arg("windows"), py::arg("pin"), py::arg("eps"),
      "State sequence (eq. 9) and start pin (eq. 15) of world state parameters.");

  m.def(
      "generation_input",
      [](const std::string& type, const VectorCRef& x_traj, const VectorCRef& x_ref,
         const VectorCRef& center, const MatrixCRef& means, const DoubleArray& covars,
         const IndexVectorCRef& durations, const DeltaWindows& windows,
         const std::string& anchoring, const std::string& pin, double eps,
         const std::optional<MatrixCRef>& start_means,
         const std::optional<DoubleArray>& start_covars, double heading) {
        const char* fn = "generation_input";
        const FrameType t = parse_frame_type(type);
        const Anchoring a = parse_anchoring(anchoring);
        const StartPin p = parse_start_pin(pin);
        const auto S = block_stack(covars, fn, "covars", means.cols());
        const StartFrame start = start_frame_of(start_means, start_covars, fn);
        Frame frame;
        GenerationInput g;
        {
          py::gil_scoped_release release;
          // A pose verb's x_traj is [x, v]: the frame is the position's.
          const Index mp = x_traj.size() == 3 + kOrientationDims ? 3 : x_traj.size();
          frame = make_frame(t, x_traj.head(mp), x_ref, center, heading);
          if (frame.valid)
            g = generation_input(frame, means, S, durations, x_traj, windows, a, p, eps, start);
        }
        RPDHMM_CHECK_ARG(frame.valid, fn, "x_ref",
                         "a reference that defines a " << type << " frame",
                         "a degenerate one (" << frame.why << ")");
        py::dict out = generation_dict(std::move(g));
        out["frame"] = std::move(frame);
        return out;
      },
      py::arg("type"), py::arg("x_traj"), py::arg("x_ref"), py::arg("center"), py::arg("means"),
      py::arg("covars"), py::arg("durations"), py::arg("windows"), py::arg("anchoring"),
      py::arg("pin"), py::arg("eps"), py::arg("start_means") = py::none(),
      py::arg("start_covars") = py::none(), py::arg("heading") = kNoHeading,
      "The generator's input in one call: make_frame(type, x_traj, x_ref, center, heading) "
      "(unused points empty), with_start_frame (with start_means (N, m) and start_covars "
      "(N, m, m)), model_to_world and pin_start (eq. 9, 12-15); a dict with the frame.");

  m.def(
      "with_start_frame",
      [](const MatrixCRef& means, const DoubleArray& covars, const MatrixCRef& start_means,
         const DoubleArray& start_covars, const VectorCRef& x_start) {
        const char* fn = "with_start_frame";
        const auto S = block_stack(covars, fn, "covars", means.cols());
        const StartFrame start = start_frame_of(start_means, start_covars, fn);
        StateGaussians g;
        {
          py::gil_scoped_release release;
          g = with_start_frame(means, S, start, x_start, fn);
        }
        const Index D = g.means.cols();
        return py::make_tuple(std::move(g.means), to_block_array(g.covars, D));
      },
      py::arg("means"), py::arg("covars"), py::arg("start_means"), py::arg("start_covars"),
      py::arg("x_start"),
      "Each state's Gaussian times its position Gaussian relative to the start: "
      "(means (N, D), covars (N, D, D)).");
}

}  // namespace python
}  // namespace rpdhmm
