#include "server/convert/session.h"

#include "server/convert/convert.h"

namespace aloft::convert {

server::Layer FromProto(v1::MapLayer layer) {
  switch (layer) {
    case v1::MAP_LAYER_POINT_CLOUD: return server::Layer::kPointCloud;
    case v1::MAP_LAYER_OCCUPANCY: return server::Layer::kOccupancy;
    case v1::MAP_LAYER_ESDF: return server::Layer::kEsdf;
    default: return server::Layer::kRawPoints;
  }
}

v1::MapLayer ToProto(server::Layer layer) {
  switch (layer) {
    case server::Layer::kRawPoints: return v1::MAP_LAYER_RAW_POINTS;
    case server::Layer::kPointCloud: return v1::MAP_LAYER_POINT_CLOUD;
    case server::Layer::kOccupancy: return v1::MAP_LAYER_OCCUPANCY;
    case server::Layer::kEsdf: return v1::MAP_LAYER_ESDF;
  }
  return v1::MAP_LAYER_UNSPECIFIED;
}

server::SessionParams FromProto(const v1::SessionParams& p) {
  server::SessionParams out;
  out.vehicle = p.vehicle();
  out.bounds = FromProto(p.bounds());
  out.resolution_m = p.resolution_m();
  out.robot_radius_m = p.robot_radius_m();
  out.limits = FromProto(p.limits());
  if (p.layers_size() > 0) out.layers.clear();
  for (int layer : p.layers()) out.layers.push_back(FromProto(static_cast<v1::MapLayer>(layer)));
  if (p.has_raw_point_spacing_m()) out.raw_point_spacing_m = p.raw_point_spacing_m();
  return out;
}

void ToProto(const server::SessionParams& params, v1::SessionParams* p) {
  p->set_vehicle(params.vehicle);
  ToProto(params.bounds, p->mutable_bounds());
  p->set_resolution_m(params.resolution_m);
  p->set_robot_radius_m(params.robot_radius_m);
  ToProto(params.limits, p->mutable_limits());
  for (server::Layer l : params.layers) p->add_layers(ToProto(l));
  p->set_raw_point_spacing_m(server::RawPointSpacing(params));
}

void ToProto(const server::Session& s, double idle_ttl_s, v1::SessionInfo* out) {
  out->set_session_id(s.id());
  ToProto(s.params(), out->mutable_params());
  out->set_created_unix_s(s.created_unix_s());
  out->set_last_used_unix_s(s.last_used_unix_s());
  out->set_idle_ttl_s(idle_ttl_s);
  out->set_point_count(s.point_count());
  out->set_requests_served(s.requests_served());
}

void AddLayerInfo(v1::MapLayer layer, std::uint64_t elements, std::uint64_t memory_bytes, double last_update_s,
                  const Box& bounds, v1::GetMapInfoResponse* resp) {
  v1::LayerInfo* info = resp->add_layers();
  info->set_layer(layer);
  info->set_element_count(elements);
  info->set_memory_bytes(memory_bytes);
  info->set_last_update_s(last_update_s);
  ToProto(bounds, info->mutable_bounds());
}

}  // namespace aloft::convert
