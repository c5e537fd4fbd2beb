// Khronos' glTF validator on one file: prints its report's issues as JSON.
//   NODE_PATH=.tools/node_modules node scripts/gltf_validate.js FILE.glb
const fs = require('fs');
const validator = require('gltf-validator');
const data = new Uint8Array(fs.readFileSync(process.argv[2]));
validator.validateBytes(data)
  .then(r => { console.log(JSON.stringify(r)); })
  .catch(e => { console.error(String(e)); process.exit(3); });
