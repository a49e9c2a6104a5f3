// Files on the user's machine: saving text the daemon produced (a parameter file, a
// recording) and reading a file the user picks. Both stay in the browser: a Blob URL to
// save, a FileReader to read; nothing leaves this origin and the daemon never needs a path.
import { h } from './dom.js';

// Parameter files are a few kilobytes; anything far larger is not one.
export const MAX_PARAMETER_FILE_BYTES = 1 << 20;

// Offers `text` as a download named `filename`. Returns the name and the size in bytes.
export function saveTextFile(filename, text, type = 'text/plain') {
  const blob = new Blob([text], { type: `${type};charset=utf-8` });
  const url = URL.createObjectURL(blob);
  const a = h('a', { href: url, download: filename, hidden: true });
  document.body.append(a);
  a.click();
  a.remove();
  // The download has started by then; the URL would keep the text in memory otherwise.
  setTimeout(() => URL.revokeObjectURL(url), 30000);
  return { name: filename, bytes: blob.size };
}

// Lets the user pick one file and reads it as UTF-8 text: {name, text}, or null when the
// picker was closed without a file. `input` is the page's <input type=file> for this action
// (one per button, so tests and assistive technology can reach it).
export function readPickedFile(input, { maxBytes = MAX_PARAMETER_FILE_BYTES } = {}) {
  return new Promise((resolve, reject) => {
    const onChange = () => {
      cleanup();
      const file = input.files?.[0];
      input.value = '';
      if (!file) return resolve(null);
      if (file.size > maxBytes) {
        return reject(Object.assign(new Error(`${file.name} is ${Math.round(file.size / 1024)} KB, too large for a parameter file`),
          { errorName: 'fileTooLarge', hint: 'choose the .ini file shimmercal or the Shimmer application saved' }));
      }
      const reader = new FileReader();
      reader.onload = () => resolve({ name: file.name, text: String(reader.result) });
      reader.onerror = () => reject(Object.assign(new Error(`${file.name} could not be read: ${reader.error?.message || 'unknown error'}`),
        { errorName: 'fileUnreadable', hint: 'check that the file is still there and readable, then choose it again' }));
      reader.readAsText(file, 'utf-8');
    };
    // The picker closed without a choice: no change event; `cancel` says so where supported.
    const onCancel = () => {
      cleanup();
      resolve(null);
    };
    const cleanup = () => {
      input.removeEventListener('change', onChange);
      input.removeEventListener('cancel', onCancel);
    };
    input.addEventListener('change', onChange);
    input.addEventListener('cancel', onCancel);
    input.click();
  });
}

// A hidden file input for a button that loads a parameter file.
export function parameterFileInput(id) {
  return h('input', { type: 'file', id, accept: '.ini,text/plain', hidden: true, 'data-file-input': id });
}
