#pragma once
/// \file
/// `Similarity3<S>` lives in core/ (every layer's results carry one); this header keeps the
/// path that cloud users include.
#include "cadfit/core/similarity.hpp"
