#include "bindings.hpp"

namespace rpdhmm {
namespace python {

void bind_generator(py::module_& m) { (void)m; }

}  // namespace python
}  // namespace rpdhmm
