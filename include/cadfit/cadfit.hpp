#pragma once
/// \file
/// Everything cadfit offers, in one include. Each header also stands alone.
#include "cadfit/core/status.hpp"
#include "cadfit/core/parallel.hpp"
#include "cadfit/core/result.hpp"
#include "cadfit/core/registration.hpp"
#include "cadfit/cloud/traits.hpp"
#include "cadfit/cloud/eigen.hpp"
#include "cadfit/cloud/cloud.hpp"
#include "cadfit/cloud/similarity.hpp"
#include "cadfit/search/kdtree.hpp"
#include "cadfit/estimate/umeyama.hpp"
#include "cadfit/estimate/point_to_plane.hpp"
#include "cadfit/estimate/pca.hpp"
#include "cadfit/estimate/normals.hpp"
#include "cadfit/mesh/triangle_mesh.hpp"
