#pragma once
/// \file
/// Moved to cadfit/viz/draw.hpp (pictures sit above camera/ in the layer table); this
/// forwarding header goes once every includer has moved.
#include "cadfit/viz/draw.hpp"
