// The independent side of mavlink_crosscheck_test: node-mavlink encodes and
// decodes the messages the bridge exchanges, and aloft's codec must agree
// with it byte for byte.
//   node mavlink_crosscheck.mjs generate FILE COUNT SEED  random messages of each type, one frame (hex) a line
//   node mavlink_crosscheck.mjs check FILE                parse each frame, re-encode it, compare the bytes
import { readFileSync, writeFileSync } from 'node:fs'
import { MavLinkProtocolV2, MavLinkPacketSplitter, MavLinkPacketParser, minimal, common } from 'node-mavlink'

const CLASSES = [minimal.Heartbeat, common.AttitudeQuaternion, common.LocalPositionNed, common.CommandLong,
  common.CommandAck, common.SetPositionTargetLocalNed, common.Odometry]
const BY_ID = Object.fromEntries(CLASSES.map((c) => [c.MSG_ID, c]))

// mulberry32: a small seeded generator, so that a failure can be re-run.
function generator(seed) {
  let a = seed >>> 0
  return () => {
    a = (a + 0x6D2B79F5) >>> 0
    let t = a
    t = Math.imul(t ^ (t >>> 15), t | 1)
    t ^= t + Math.imul(t ^ (t >>> 7), t | 61)
    return ((t ^ (t >>> 14)) >>> 0) / 4294967296
  }
}

function randomValue(type, next) {
  const int = (bits) => Math.floor(next() * 2 ** bits)
  switch (type) {
    case 'uint8_t':
    case 'uint8_t_mavlink_version': return int(8)
    case 'int8_t': return int(8) - 128
    case 'uint16_t': return int(16)
    case 'int16_t': return int(16) - 32768
    case 'uint32_t': return int(32)
    case 'int32_t': return int(32) - 2 ** 31
    case 'uint64_t': return (BigInt(int(32)) << 32n) | BigInt(int(32))
    case 'float': return Math.fround((next() - 0.5) * 200)
    default: throw new Error(`no generator for ${type}`)
  }
}

function randomMessage(clazz, next) {
  const m = new clazz()
  for (const f of clazz.FIELDS) {
    // Extensions are zero in every other message, so that both the
    // truncated and the full forms are covered.
    const zero = f.extension && next() < 0.5
    const type = f.type.replace('[]', '')
    const value = () => (zero ? (type === 'uint64_t' ? 0n : 0) : randomValue(type, next))
    m[f.name] = f.length > 0 ? Array.from({ length: f.length }, value) : value()
  }
  return m
}

const [mode, file, countArg, seedArg] = process.argv.slice(2)
if (mode === 'generate') {
  const next = generator(Number(seedArg ?? 1))
  const lines = []
  let seq = 0
  for (const clazz of CLASSES) {
    for (let i = 0; i < Number(countArg); ++i) {
      const protocol = new MavLinkProtocolV2(1 + (i % 254), 191)
      lines.push(protocol.serialize(randomMessage(clazz, next), seq).toString('hex'))
      seq = (seq + 1) % 256
    }
  }
  writeFileSync(file, lines.join('\n') + '\n')
  console.log(`node-mavlink: ${lines.length} frames written`)
} else if (mode === 'check') {
  const frames = readFileSync(file, 'utf8').trim().split('\n')
  const splitter = new MavLinkPacketSplitter()
  const parser = splitter.pipe(new MavLinkPacketParser())
  const packets = []
  parser.on('data', (p) => packets.push(p))
  for (const hex of frames) splitter.write(Buffer.from(hex, 'hex'))
  splitter.end()
  parser.on('end', () => {
    let mismatches = 0
    if (packets.length !== frames.length) {
      console.log(`node-mavlink parsed ${packets.length} of ${frames.length} frames`)
      process.exit(1)
    }
    packets.forEach((p, i) => {
      const clazz = BY_ID[p.header.msgid]
      const data = p.protocol.data(p.payload, clazz)
      const again = new MavLinkProtocolV2(p.header.sysid, p.header.compid).serialize(data, p.header.seq).toString('hex')
      if (again !== frames[i]) {
        if (++mismatches <= 5) console.log(`frame ${i} (message ${p.header.msgid}): aloft ${frames[i]} node ${again}`)
      }
    })
    console.log(`node-mavlink: ${packets.length - mismatches} of ${packets.length} frames byte-identical`)
    process.exit(mismatches === 0 ? 0 : 1)
  })
  parser.resume()
} else {
  console.log('usage: mavlink_crosscheck.mjs generate FILE COUNT SEED | check FILE')
  process.exit(2)
}
