#include "retherm/oa/grueneisen.h"

#include "validation.h"

namespace retherm::oa {

void GrueneisenModel::Validate() const {
  internal::RequireRange("calibration.grueneisen_offset", offset, 0.0, 1.0, true);
  internal::RequireRange("calibration.grueneisen_slope_per_c", slope_per_c, 0.0, 1.0, true);
}

}  // namespace retherm::oa
