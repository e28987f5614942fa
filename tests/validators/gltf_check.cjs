#!/usr/bin/env node
// Runs the Khronos glTF validator (npm gltf-validator) on a GLB.
// usage: node gltf_check.cjs FILE.glb [ACCEPTED_WARNING_CODE ...]
// Prints a JSON summary; exits 1 on any error, or on any warning whose code is not listed as accepted.
'use strict';
const fs = require('fs');
const path = require('path');
const validator = require(path.join(__dirname, '..', '..', 'node_modules', 'gltf-validator'));

const [file, ...accepted] = process.argv.slice(2);
const bytes = new Uint8Array(fs.readFileSync(file));
validator
    .validateBytes(bytes, { uri: path.basename(file), format: 'glb', maxIssues: 0 })
    .then((report) => {
        const msgs = report.issues.messages;
        const bad = msgs.filter((m) => m.severity === 0 || (m.severity === 1 && !accepted.includes(m.code)));
        const out = {
            file,
            validatorVersion: report.validatorVersion,
            numErrors: report.issues.numErrors,
            numWarnings: report.issues.numWarnings,
            numInfos: report.issues.numInfos,
            numHints: report.issues.numHints,
            codes: [...new Set(msgs.map((m) => `${['error', 'warning', 'info', 'hint'][m.severity]}:${m.code}`))],
            rejected: bad.slice(0, 20),
            infos: msgs.filter((m) => m.severity >= 2).slice(0, 10),
            info: report.info,
            ok: bad.length === 0,
        };
        console.log(JSON.stringify(out, null, 1));
        process.exit(out.ok ? 0 : 1);
    })
    .catch((e) => {
        console.error('validation failed to run:', e);
        process.exit(2);
    });
